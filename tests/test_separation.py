"""Markers kept apart in the image (vsplan.constraints.separation, vsplan.planning.separation): the gap and
its gradient, the linearized rows, the rounds of the planner, and the closed loop they mend."""

from dataclasses import replace

import numpy as np
import pytest

import vsplan.planning.planner
from vsplan.camera import Camera
from vsplan.constraints.separation import SeparationConstraint, image_radius, marker_gaps
from vsplan.generate import random_scenario
from vsplan.planning.planner import plan
from vsplan.planning.problem import PlanningProblem
from vsplan.planning.result import dense_samples, path_poses
from vsplan.planning.separation import GAP_TOL_PX, SEPARATION_TOL_PX, least_gaps, pairs, required_gaps
from vsplan.rotations import exp_so3
from vsplan.scenario import load_scenario, scenario_from_dict
from vsplan_sim.episode import run_episode, summary

CAM = Camera(640, 480, 600.0, 560.0, 330.0, 235.0, 1.5)


def _random_pairs(rng, count):
    """Pairs of points 0.6-1.4 m in front of the identity camera, and a nearby camera centre."""
    M = rng.uniform([-0.3, -0.3, 0.6], [0.3, 0.3, 1.4], size=(2, count, 3))
    return M[0], M[1]


def test_the_gap_s_gradient_is_its_finite_difference():
    rng = np.random.default_rng(4)
    M_a, M_b = _random_pairs(rng, 5)
    for _ in range(10):
        R = exp_so3(rng.normal(0.0, 0.2, 3))
        t = rng.normal(0.0, 0.05, 3)
        _, grad = marker_gaps(CAM, M_a, M_b, 0.02, R, t, gradient=True)
        h = 1e-6

        def gap(t_, R=R):
            return marker_gaps(CAM, M_a, M_b, 0.02, R, t_)[0]

        fd = np.stack([(gap(t + h * e) - gap(t - h * e)) / (2 * h) for e in np.eye(3)], axis=-1)
        np.testing.assert_allclose(grad, fd, rtol=1e-6, atol=1e-4)


def test_the_image_radius_is_the_sphere_s_radial_extent():
    """A sphere at angle theta off the axis, seen at angular radius alpha = asin(r / d), spans
    f tan(theta +- alpha) along the radial line: its half is ``f r d / Z^2`` to first order."""
    cam = Camera(2000, 2000, 800.0, 800.0, 1000.0, 1000.0)
    for theta in (0.0, 0.3, 0.6):
        d, r = 1.0, 1e-4
        X = d * np.array([np.sin(theta), 0.0, np.cos(theta)])
        alpha = np.arcsin(r / d)
        exact = 800.0 * (np.tan(theta + alpha) - np.tan(theta - alpha)) / 2.0
        assert image_radius(cam, X, r) == pytest.approx(exact, rel=1e-6)


def test_the_rows_are_the_gap_linearized_and_the_residual_the_exact_one():
    rng = np.random.default_rng(5)
    M_a, M_b = _random_pairs(rng, 3)
    R = np.stack([exp_so3(rng.normal(0.0, 0.2, 3)) for _ in range(4)])
    t0 = rng.normal(0.0, 0.05, (4, 3))
    gap = np.array([3.0, 4.0, 5.0])
    c = SeparationConstraint(CAM, M_a, M_b, 0.015, gap, t0)
    rows = c.rows(R)
    np.testing.assert_allclose(np.linalg.norm(rows.G, axis=-1), 1.0)
    np.testing.assert_allclose(rows.residual(t0), c.residual(R, t0), atol=1e-12)
    g0, grad = marker_gaps(CAM, M_a, M_b, 0.015, R, t0, gradient=True)
    np.testing.assert_allclose(rows.residual(t0) * np.linalg.norm(grad, axis=-1), gap - g0, atol=1e-9)
    t = t0 + rng.normal(0.0, 0.01, (4, 3))  # away from t0: the rows are the tangent, the residual exact
    g, _ = marker_gaps(CAM, M_a, M_b, 0.015, R, t)
    np.testing.assert_allclose(c.residual(R, t) * np.linalg.norm(grad, axis=-1), gap - g, atol=1e-9)
    linear = g0 + (grad * (t - t0)[:, None, :]).sum(axis=-1)
    np.testing.assert_allclose(rows.residual(t) * np.linalg.norm(grad, axis=-1), gap - linear, atol=1e-9)


def _scenario(seed, index, family="free"):
    d = random_scenario(seed, index, family)
    return scenario_from_dict(d, name=d["name"], source=d["name"])


def _brute_least_gaps(p):
    """The least gap of every pair at the waypoints and every dense sample (no screening)."""
    problem = p.problem
    sig, t = p.sigmas, p.planned_positions
    seg, lam = dense_samples(problem, sig, t)
    s = np.concatenate([sig, sig[seg] + lam * (sig[seg + 1] - sig[seg])])
    R, t_s = path_poses(problem.rotation_path, sig, t, s)
    a, b = pairs(len(problem.points_w))
    g, _ = marker_gaps(
        problem.camera, problem.points_w[a], problem.points_w[b], problem.marker_radius_m, R, t_s
    )
    return g.min(axis=0)


def test_random_s22_001_keeps_its_markers_apart_where_the_first_plan_merged_them():
    """The first plan brings markers 2 and 4 of ``random_s22_001`` to overlap; the rounds move the
    path until every pair keeps its 4 px (within the tolerance), at the waypoints and between."""
    problem = PlanningProblem.from_scenario(_scenario(22, 1))
    first = vsplan.planning.planner._plan_rotation(0.0, problem)  # the plan without the rounds
    a, b = pairs(len(problem.points_w))
    gaps, brute = least_gaps(first), _brute_least_gaps(first)
    assert np.all(gaps >= brute - 1e-12) and np.all(gaps <= brute + GAP_TOL_PX)
    k = int(np.argmin(gaps))
    assert (a[k], b[k]) == (2, 4) and gaps[k] < 0.0  # they overlap
    p = plan(problem)
    kept = _brute_least_gaps(p)
    assert kept.min() >= problem.settings.separation_px - SEPARATION_TOL_PX
    assert kept.min() - 1e-12 <= p.min_separation_px <= kept.min() + GAP_TOL_PX
    assert p.separation_short_px <= SEPARATION_TOL_PX
    assert len(p.problem.separation) >= 1
    assert p.problem.camera.margins_batch(problem.points_w, *p.poses(p.sigmas)).min() >= 22.0 - 1e-6


def test_a_plan_whose_markers_keep_apart_is_the_first_plan_to_the_last_bit():
    problem = PlanningProblem.from_scenario(load_scenario("paper"))
    first = vsplan.planning.planner._plan_rotation(0.0, problem)
    p = plan(problem)
    np.testing.assert_array_equal(p.planned_positions, first.planned_positions)
    assert p.problem.separation == ()
    assert p.min_separation_px == pytest.approx(least_gaps(first).min(), abs=0.0)
    assert p.min_separation_px > 10.0 and p.separation_short_px == 0.0


def test_no_path_on_a_rail_keeps_two_markers_apart_and_the_plan_says_so():
    """``random_rail_s1_007``: on its 1 cm rail two markers' images touch (-0.12 px) and no path
    keeps them 4 px apart: the plan is the first one, with the shortfall."""
    problem = PlanningProblem.from_scenario(_scenario(1, 7, "rail"))
    first = vsplan.planning.planner._plan_rotation(0.0, problem)
    p = plan(problem)
    np.testing.assert_array_equal(p.planned_positions, first.planned_positions)
    assert not p.problem.separate
    short = float((required_gaps(problem) - least_gaps(first)).max())
    assert p.separation_short_px == pytest.approx(short, abs=1e-12)
    assert p.separation_short_px > 4.0


def test_an_end_view_with_its_markers_closer_sets_what_the_pair_keeps():
    """`paper`'s desired view has two markers' images 13.7 px apart: asked for 20 px, that pair
    keeps what the view has (the gaps computed here from the projections), the others 20 px."""
    s = load_scenario("paper")
    problem = PlanningProblem.from_scenario(
        replace(s, constraints=replace(s.constraints, separation_px=20.0))
    )
    a, b = pairs(len(problem.points_w))
    ends = []
    for T in (problem.T_wc_initial, problem.T_wc_desired):
        uv, Z = problem.camera.project(problem.points_w, T)
        X = (problem.points_w - T.t) @ T.R
        rho = (
            max(problem.camera.fx, problem.camera.fy)
            * problem.marker_radius_m
            * np.linalg.norm(X, axis=1)
            / Z**2
        )
        ends.append(np.linalg.norm(uv[a] - uv[b], axis=1) - rho[a] - rho[b])
    expected = np.minimum(20.0, np.minimum(*ends))
    np.testing.assert_allclose(required_gaps(problem), expected, atol=1e-9)
    assert expected.min() == pytest.approx(13.68, abs=0.01) and np.sum(expected < 20.0) == 1
    p = plan(problem)
    assert p.problem.separation == () and p.separation_short_px == 0.0
    assert np.all(least_gaps(p) >= expected - SEPARATION_TOL_PX)


def test_the_separation_rounds_mend_the_closed_loop_of_random_s22_001():
    """Rendered, the markers that the first plan merged stay apart: the episode converges with
    the 20 px margin (it ended ``feature_lost``, point 2 merged with point 4)."""
    s = summary(run_episode(_scenario(22, 1), "planned"))
    assert s["status"] == "converged", s["message"]
    assert s["min_margin_px"]["true"] >= 20.0
    assert s["plan_separation_short_px"] <= SEPARATION_TOL_PX


def test_a_target_of_many_points_is_not_checked():
    s = load_scenario("paper")
    rng = np.random.default_rng(0)
    lo, hi = s.target_points.min(axis=0), s.target_points.max(axis=0)
    many = np.vstack([s.target_points, rng.uniform(lo, hi, size=(20, 3))])
    p = plan(PlanningProblem.from_scenario(replace(s, target_points=many)))
    assert p.min_separation_px is None and p.separation_short_px is None


def test_vsplan_plan_says_how_far_apart_the_markers_stay(tmp_path, capsys):
    import json

    from vsplan_cli.main import main

    assert main(["plan", "paper"]) == 0
    assert "  closest markers' images 13.68 px apart (separation 4 px)\n" in capsys.readouterr().out
    d = random_scenario(1, 7, "rail")
    path = tmp_path / "rail.json"
    path.write_text(json.dumps(d))
    assert main(["plan", str(path), "--json"]) == 0
    figures = json.loads(capsys.readouterr().out)
    assert figures["separation_short_px"] > 4.0 and figures["min_separation_px"] < 0.0
    assert main(["plan", str(path)]) == 0
    short = figures["separation_short_px"]
    assert f"; no path keeps them apart: {short:.2f} px short\n" in capsys.readouterr().out
