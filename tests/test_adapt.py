"""Turning the camera where the geodesic has no feasible centre (vsplan.planning.adapt, [planner]
rotation)."""

import dataclasses

import numpy as np
import pytest
from scipy.optimize import linprog

from vsplan.constraints import LinearRows, normalized_rows, stack_rows
from vsplan.errors import InfeasibleError
from vsplan.planning.adapt import ACCEPT, ADAPT_SLACK_M, feasibility_depth, smallest_turns
from vsplan.planning.planner import plan
from vsplan.planning.problem import PlanningProblem
from vsplan.planning.result import path_min_margin, summary
from vsplan.poses import Pose
from vsplan.rotations import exp_so3, look_at, rotation_angle
from vsplan.scenario import load_scenario


def _problem(name, **overrides):
    return PlanningProblem.from_scenario(load_scenario(name, overrides))


def _rows(rng, n, m):
    G = rng.normal(size=(n, m, 3))
    return LinearRows(G / np.linalg.norm(G, axis=-1, keepdims=True), rng.normal(size=(n, m)))


def _linprog_depth(G, h):
    """The depth by HiGHS: min s  s.t.  G t - s <= h, s >= -10."""
    A = np.hstack([G, -np.ones((len(h), 1))])
    r = linprog([0, 0, 0, 1], A_ub=A, b_ub=h, bounds=[(None, None)] * 3 + [(-10.0, None)], method="highs")
    assert r.status == 0
    return r.fun


@pytest.mark.parametrize("m", [5, 11])
def test_feasibility_depth_is_the_linear_program(m):
    rng = np.random.default_rng(m)
    rows = _rows(rng, 60, m)
    depth, active = feasibility_depth(rows)
    expected = np.array([_linprog_depth(rows.G[i], rows.h[i]) for i in range(60)])
    np.testing.assert_allclose(depth, expected, atol=1e-9)
    assert (depth > 0).any() and (depth < 0).any()  # both sides of feasibility were tested
    # warm-started from the active sets of a neighbouring problem: the same answers
    G = rows.G + 1e-3 * rng.normal(size=rows.G.shape)
    near = normalized_rows(G, rows.h)
    warm, _ = feasibility_depth(near, active)
    cold, _ = feasibility_depth(near)
    np.testing.assert_allclose(warm, cold, atol=1e-12)
    # and from a wrong guess too (every guess is verified)
    wrong, _ = feasibility_depth(near, np.roll(active, 1, axis=0))
    np.testing.assert_allclose(wrong, cold, atol=1e-12)


@pytest.fixture(scope="module")
def rail():
    """``rail_turn`` with the planning margin only (no uncertainty margins): the first waypoint
    that has no centre for the geodesic."""
    problem = _problem("rail_turn")
    sig = problem.straight.sigmas(problem.step)
    R = problem.straight.rotation(sig)
    rows = stack_rows(problem.constraints(sig), R, binding=True)
    depth, _ = feasibility_depth(normalized_rows(rows.G, rows.h))
    return problem, sig, R, depth


def test_rail_turn_has_waypoints_without_a_centre_for_the_geodesic(rail):
    problem, _, _, depth = rail
    assert depth[0] < 0 and depth[-1] < 0  # the views themselves are fine
    assert (depth > 1e-3).sum() > 10  # ... but many waypoints have no centre in the box
    with pytest.raises(InfeasibleError) as e:
        plan(dataclasses.replace(problem, rotation="geodesic"))
    assert set(e.value.groups) == {"visibility", "workspace"}
    assert 'rotation = "adapt"' in str(e.value)


def _kept(problem, sigma, R, turns, slack=ACCEPT * ADAPT_SLACK_M):
    """Whether the rotation ``R`` at ``sigma`` turned by each of ``turns`` (K, 3) leaves a
    centre ``slack`` [m] inside every row."""
    rows = stack_rows(problem.constraints(np.full(len(turns), sigma)), R @ exp_so3(turns), binding=True)
    return feasibility_depth(normalized_rows(rows.G, rows.h))[0] <= -slack


def test_smallest_turn_is_feasible_and_smaller_than_every_sampled_turn(rail):
    problem, sig, R, depth = rail
    i = np.flatnonzero(depth > 1e-3)[[0, -1]]  # the first and the last waypoint without a centre
    omega, found = smallest_turns(problem, sig[i], R[i])
    assert found.all()
    for k, w in zip(i, omega, strict=True):
        assert _kept(problem, sig[k], R[k], w[None])[0]
        # an independent search: no turn of 98 % of its angle or less, along any of 200 random
        # directions (25 angles each), keeps the slack the SQP aims at
        u = np.random.default_rng(int(k)).normal(size=(200, 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        alpha = np.linspace(0.0, 0.98 * np.linalg.norm(w), 25)
        turns = (alpha[:, None, None] * u[None]).reshape(-1, 3)
        assert not _kept(problem, sig[k], R[k], turns, ADAPT_SLACK_M).any()
        # while the same angle along the directions nearest to the SQP's keeps it for some
        near = u[np.argsort(-(u @ w))[:5]]
        assert _kept(problem, sig[k], R[k], 1.2 * np.linalg.norm(w) * near).any()


@pytest.fixture(scope="module", params=["waypoint", "path"])
def adapted(request):
    problem = _problem("rail_turn", **{"planner.method": request.param})
    return problem, plan(problem)


def test_adapted_plan_keeps_the_rail_and_every_feature(adapted):
    problem, p = adapted
    s = problem.settings
    assert p.problem.adapted_rotation is not None
    assert (p.planned_positions >= s.workspace_min - 1e-9).all()
    assert (p.planned_positions <= s.workspace_max + 1e-9).all()
    # every feature inside the planning margin, densely, with the turned rotation
    assert path_min_margin(p.problem, p.sigmas, p.planned_positions) >= s.planning_margin_px - 0.05
    R, t = p.poses(np.linspace(0.0, 1.0, 20001))
    margins = problem.camera.margins_batch(problem.points_w, R, t)
    assert margins.min() >= s.planning_margin_px - 0.05
    # the geodesic of the same centres loses a feature: the turn is what keeps it
    R_geo = problem.straight.rotation(np.linspace(0.0, 1.0, 20001))
    assert problem.camera.margins_batch(problem.points_w, R_geo, t).min() < s.margin_px
    # the ends keep the given views; the rotation is continuous and turned only a little
    assert rotation_angle(p.rotations[0].T @ problem.T_wc_initial.R) < 1e-12
    assert rotation_angle(p.rotations[-1].T @ problem.T_wc_desired.R) < 1e-12
    f = summary(p)
    assert 0.5 < f["turned_deg"] < 5.0
    steps = [rotation_angle(R[i].T @ R[i + 1]) for i in range(len(R) - 1)]
    assert np.degrees(max(steps)) < 0.1  # of 20001 samples: no jump
    assert f["min_margin_px"]["planned"] >= s.planning_margin_px - 0.05


def test_adapt_leaves_a_feasible_geodesic_alone():
    geodesic = plan(_problem("paper"))
    adapt = plan(_problem("paper", **{"planner.rotation": "adapt"}))
    assert adapt.problem.adapted_rotation is None
    np.testing.assert_array_equal(adapt.planned_positions, geodesic.planned_positions)
    np.testing.assert_array_equal(adapt.rotations, geodesic.rotations)


def test_a_target_too_large_for_the_image_is_infeasible_also_turned():
    # a rail passing 1.5 m from a 0.8 m square, which spans 30 deg there where the image (inside
    # the margin) spans 26 deg: the views at the ends see it obliquely, no rotation fits it between
    scenario = load_scenario("rail_turn")
    points = 1.6 * scenario.target_points_world
    views = [Pose(look_at(p, [0.0, 0.0, 0.0]), p) for p in ([3.0, -1.5, 0.0], [-3.0, -1.5, 0.0])]
    settings = dataclasses.replace(
        scenario.constraints,
        workspace_min=np.array([-3.01, -1.51, -0.01]),
        workspace_max=np.array([3.01, -1.49, 0.01]),
    )
    problem = PlanningProblem(scenario.camera, points, *views, settings, 0.01, rotation="adapt")
    for T in views:  # the ends see every point inside the margin
        assert problem.camera.margins(points, T).min() > settings.planning_margin_px
    with pytest.raises(InfeasibleError, match="turned toward the target") as e:
        plan(problem)
    assert "visibility" in e.value.groups
