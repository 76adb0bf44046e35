"""The planner's dense check against the plain one (every row, every sample, matrix exponentials)."""

import dataclasses

import numpy as np
import pytest
from reference import naive_segment_violations

from vsplan.planning.dense_check import segment_violations
from vsplan.planning.planner import plan
from vsplan.planning.problem import PlanningProblem
from vsplan.planning.uncertainty import TrackingModel, plan_with_uncertainty
from vsplan.scenario import load_scenario


def _cases():
    for name in ("paper", "oblique", "rotate_translate", "rotation180", "near_margin"):
        scenario = load_scenario(name)
        # the paper's per-waypoint plans: cutting their corners (below) makes segments violate rows
        problem = dataclasses.replace(PlanningProblem.from_scenario(scenario), method="waypoint")
        yield name, problem, plan(problem)
        if name in ("paper", "rotation180"):  # margins that vary along the path
            p = plan_with_uncertainty(problem, TrackingModel.from_scenario(scenario))
            yield f"{name}+uncertainty", p.problem, p


@pytest.mark.parametrize("case", list(_cases()), ids=lambda c: c[0])
def test_the_dense_check_finds_what_the_plain_one_finds(case):
    _, problem, p = case
    rng = np.random.default_rng(0)
    found = 0
    for stride, noise in [(1, 0.0), (1, 0.005), (4, 0.0), (8, 0.002), (16, 0.0), (32, 0.01)]:
        # fewer waypoints (segments then cut corners) and moved a little: segments violate rows
        k = np.unique(np.append(np.arange(0, len(p.sigmas), stride), len(p.sigmas) - 1))
        sig, R, t = p.sigmas[k], p.rotations[k], p.planned_positions[k].copy()
        t[1:-1] += rng.normal(scale=noise, size=t[1:-1].shape)
        fast = segment_violations(problem, sig, R, t)
        slow = naive_segment_violations(problem, sig, t)
        assert len(fast) == len(slow)
        np.testing.assert_allclose(fast, slow, rtol=0, atol=1e-12)
        found += len(fast)
    assert found > 20  # the comparison saw violations, not only clean paths


def test_a_plan_has_no_violation_left():
    problem = PlanningProblem.from_scenario(load_scenario("paper"))
    p = plan(problem)
    assert len(segment_violations(problem, p.sigmas, p.rotations, p.planned_positions)) == 0


def test_many_points_plan_as_with_all_points_and_keep_every_point_inside(monkeypatch):
    problem = _box_points(PlanningProblem.from_scenario(load_scenario("paper")), 252, 3)
    p = plan(problem)
    R, t = p.poses(np.linspace(0.0, 1.0, 20001))
    margins = problem.camera.margins_batch(problem.points_w, R, t).min(axis=1)
    # some of the random points start (and end) inside the margin; from there on they are kept
    assert margins.min() >= min(problem.settings.margin_px, margins[0], margins[-1]) - 1e-6
    assert margins[200:-200].min() >= problem.settings.margin_px
    # the same plan with every point in every step (no support points)
    monkeypatch.setattr("vsplan.planning.planner.support_points", lambda q: np.arange(len(q.points_w)))
    every = plan(problem)
    assert len(every.sigmas) == len(p.sigmas)
    np.testing.assert_allclose(every.planned_positions, p.planned_positions, rtol=0, atol=1e-9)


@pytest.mark.parametrize("name", ["paper", "rotation180"])
@pytest.mark.parametrize("stride", [1, 8])
def test_a_row_stays_within_the_second_order_bound_of_its_chord(name, stride):
    """The rise of every point row above its chord along a segment, sampled finely with poses
    from matrix exponentials, stays below the bound the dense check clears pairs with, and the
    depth below its smaller end by at most ``depth_drop``; with margins that vary along the path."""
    from vsplan.planning.dense_check import _Segments

    scenario = load_scenario(name)
    p = plan_with_uncertainty(PlanningProblem.from_scenario(scenario), TrackingModel.from_scenario(scenario))
    problem = p.problem
    k = np.unique(np.append(np.arange(0, len(p.sigmas), stride), len(p.sigmas) - 1))
    sig, t_wp = p.sigmas[k], p.planned_positions[k].copy()
    t_wp[1:-1] += np.random.default_rng(1).normal(scale=0.003, size=t_wp[1:-1].shape)
    J, N = len(sig) - 1, len(problem.points_w)
    res, rise = _fine_rise(problem, sig, t_wp, 201)
    rise = rise.reshape(J, 5, N).max(axis=1)  # (J, N): over the point's rows
    dist = np.linalg.norm(problem.points_w[None] - t_wp[:, None], axis=-1)
    segments = _Segments.of(problem, sig, t_wp)
    _, bound = segments.bounds(np.maximum(dist[:-1], dist[1:]))
    assert segments.smooth.all()  # the geodesic turns at one rate
    assert np.all(rise <= bound + 1e-12)
    assert (rise / bound).max() > 0.2  # the bound is not loose by orders of magnitude
    Z = -res.reshape(J, -1, 5, N)[..., 4, :]  # depth rows: depth_min - Z
    drop = np.minimum(Z[:, 0], Z[:, -1]) - Z.min(axis=1)
    assert np.all(drop <= segments.depth_drop(np.maximum(dist[:-1], dist[1:])) + 1e-12)


def test_a_segment_across_a_key_of_a_turned_rotation_is_left_to_the_samples():
    from vsplan.planning.dense_check import _Segments
    from vsplan.rotation_path import KeyedRotation

    problem = PlanningProblem.from_scenario(load_scenario("paper"))
    st = problem.straight
    keys = np.array([0.0, 0.5, 1.0])
    turned = dataclasses.replace(problem, adapted_rotation=KeyedRotation(keys, st.rotation(keys)))
    sig = np.array([0.0, 0.3, 0.45, 0.55, 0.8, 1.0])
    segments = _Segments.of(turned, sig, st.position(sig))
    np.testing.assert_array_equal(segments.smooth, [True, True, False, True, True])
    _, bound = segments.bounds(np.ones((5, 4)))
    assert np.isinf(bound[2]).all() and np.isfinite(bound[[0, 1, 3, 4]]).all()


@pytest.mark.parametrize("shell", [False, True], ids=["box", "sphere"])
@pytest.mark.parametrize("name", ["paper", "near_margin"])
def test_the_check_with_support_points_finds_what_the_plain_one_finds_with_every_point(name, shell):
    """Many points: the reduced check (support points, the others through the hull vertices'
    bound and then one by one) against the plain check of every row of every point (with the
    samples counted from the support points' image motion, as the planner counts them); points
    in a box, and on a sphere (every point a vertex of the hull)."""
    from vsplan.planning.support import support_points

    base = PlanningProblem.from_scenario(load_scenario(name))
    P = base.points_w
    rng = np.random.default_rng(5)
    extra = P.mean(0) + (rng.random((60, 3)) - 0.5) * np.maximum(np.ptp(P, axis=0), 0.05) * 0.98
    if shell:  # on the sphere through the target's corners (a rectangle's are on one)
        d = rng.normal(size=(60, 3))
        radius = np.linalg.norm(P - P.mean(0), axis=1).max()
        extra = P.mean(0) + radius * d / np.linalg.norm(d, axis=1, keepdims=True)
    full = dataclasses.replace(base, points_w=np.vstack([P, extra]))
    if shell:  # only the hull's vertices (Qhull leaves out points within its rounding of a facet)
        full = dataclasses.replace(full, points_w=full.points_w[full.hull])
    assert (len(full.hull) == len(full.points_w)) == shell
    reduced = dataclasses.replace(full, points_w=full.points_w[support_points(full)])
    p = plan(full)
    found = 0
    for stride, noise in [(1, 0.0), (4, 0.002), (16, 0.0), (32, 0.01)]:
        k = np.unique(np.append(np.arange(0, len(p.sigmas), stride), len(p.sigmas) - 1))
        sig, R, t = p.sigmas[k], p.rotations[k], p.planned_positions[k].copy()
        t[1:-1] += rng.normal(scale=noise, size=t[1:-1].shape)
        fast = segment_violations(reduced, sig, R, t, full)
        slow = naive_segment_violations(full, sig, t, count_points=reduced.points_w)
        np.testing.assert_allclose(fast, slow, rtol=0, atol=1e-12)
        found += len(fast)
    assert found > 10


@pytest.mark.parametrize("name", ["paper", "near_margin"])
def test_every_point_excess_is_bounded_by_the_hull_vertices_and_exact_where_it_is_not_cleared(name):
    """``_every_point`` on the first segments' samples (where end rows sit inside the planning
    margin) against every point's excess computed plainly: an upper bound everywhere, below the
    tolerance's bound where it clears, and the exact excess where nothing is cleared."""
    from vsplan.constraints import stack_residuals
    from vsplan.planning.dense_check import _every_point, _Samples, _Segments

    full = _box_points(PlanningProblem.from_scenario(load_scenario(name)), 120, 7)
    p = plan(full)
    k = np.unique(np.append(np.arange(0, len(p.sigmas), 8), len(p.sigmas) - 1))
    sig, R, t = p.sigmas[k], p.rotations[k], p.planned_positions[k]
    segments = _Segments.of(full, sig, t)
    j = np.arange(4)  # the first segments, and their samples (10 each)
    samples = _Samples.of_segments(sig, t, j, np.full(len(sig) - 1, 10))
    every = np.arange(len(samples.s))
    res_wp = stack_residuals(full.constraints(sig), R, t)
    res = stack_residuals(full.constraints(samples.s), full.rotation_path.rotation(samples.s), samples.t)
    lam = samples.lam[:, None]
    allowed = np.maximum(0.0, (1.0 - lam) * res_wp[samples.seg] + lam * res_wp[samples.seg + 1])
    plain = (res - allowed).max(axis=1)
    lower = np.full(len(sig) - 1, 1e-5)
    bounded = _every_point(full, sig, R, t, samples, every, segments, lower)
    assert np.all(bounded >= plain - 1e-12)
    assert np.any(bounded <= 1e-5)  # cleared by the vertices' bound
    exact = _every_point(full, sig, R, t, samples, every, segments, np.full(len(sig) - 1, -np.inf))
    np.testing.assert_allclose(exact, plain, rtol=0, atol=1e-12)


def _fine_rise(problem: PlanningProblem, sig, t_wp, L: int):
    """Every row's residuals (J, L, 5 N) at ``L`` samples of each segment between the waypoints
    ``sig``, ``t_wp`` (the geodesic's rotations from matrix exponentials), and its largest rise
    above its chord on each segment (J, 5 N)."""
    from vsplan.constraints import stack_residuals
    from vsplan.rotations import exp_so3

    st = problem.straight
    lam = np.linspace(0.0, 1.0, L)
    s = sig[:-1, None] + lam * np.diff(sig)[:, None]  # (J, L)
    R = st.T_wc_desired.R @ exp_so3((1.0 - s.reshape(-1))[:, None] * st.P0[3:])
    t = t_wp[:-1, None, :] + lam[:, None] * np.diff(t_wp, axis=0)[:, None, :]
    res = stack_residuals(problem.constraints(s.reshape(-1)), R, t.reshape(-1, 3)).reshape(
        len(sig) - 1, L, -1
    )
    chord = (1.0 - lam)[None, :, None] * res[:, :1] + lam[None, :, None] * res[:, -1:]
    return res, (res - chord).max(axis=1)


def _box_points(problem: PlanningProblem, n: int, seed: int) -> PlanningProblem:
    """``problem`` with ``n`` more points, random in the target's bounding box (at least 5 cm
    thick), seed ``seed``."""
    P = problem.points_w
    rng = np.random.default_rng(seed)
    extra = P.mean(0) + (rng.random((n, 3)) - 0.5) * np.maximum(np.ptp(P, axis=0), 0.05) * 0.98
    return dataclasses.replace(problem, points_w=np.vstack([P, extra]))


@pytest.mark.parametrize("name", ["paper", "near_margin"])
def test_the_hull_vertex_bound_is_the_largest_excess_of_the_vertices_computed_plainly(name):
    """``_vertex_bound`` (one matrix product with the points per row) against the residuals of
    every vertex at every sample from the rows, and their chords from the ends' residuals."""
    from vsplan.planning.dense_check import _Samples, _vertex_bound

    scenario = load_scenario(name)
    p = plan_with_uncertainty(
        _box_points(PlanningProblem.from_scenario(scenario), 80, 11), TrackingModel.from_scenario(scenario)
    )
    problem = dataclasses.replace(p.problem, points_w=p.problem.points_w[p.problem.hull])
    sig, R, t = p.sigmas, p.rotations, p.planned_positions.copy()
    t[1:-1] += np.random.default_rng(2).normal(scale=0.003, size=t[1:-1].shape)
    j = np.arange(0, len(sig) - 1, 3)
    samples = _Samples.of_segments(sig, t, j, np.full(len(sig) - 1, 7))
    seg = samples.seg
    R_s = problem.rotation_path.rotation(samples.s)
    w = np.concatenate([seg, seg + 1])  # every sample's segment ends, as segments of their own
    S, lam = len(seg), samples.lam[:, None]
    local = _Samples(np.arange(S), samples.lam, samples.s, samples.t)
    for c_wp, c_s in zip(problem.constraints(sig[w]), problem.constraints(samples.s), strict=True):
        r_ends = c_wp.residual(R[w], t[w])  # (2 S, q n)
        r = c_s.residual(R_s, samples.t)  # (S, q n)
        q, n = c_s.rows_per_point, len(problem.points_w)
        chord = (1.0 - lam) * r_ends[:S] + lam * r_ends[S:]
        plain = np.minimum((r - chord).reshape(S, q, n).max(axis=2), r.reshape(S, q, n).max(axis=2)).max(
            axis=1
        )
        fast = _vertex_bound(problem, c_wp, c_s, R[w], t[w], R_s, local)
        np.testing.assert_allclose(fast, plain, rtol=0, atol=1e-12)
        assert np.ptp(plain) > 1e-3  # not one value everywhere


@pytest.mark.parametrize("name", ["paper", "rotation180"])
def test_no_point_of_many_rises_above_its_chord_by_more_than_the_bound_of_any_point(name):
    """``_rise_of_any``, from the hull vertices only, bounds the rise above its chord of every
    row of every point of a target of 124 points on finely sampled segments (poses from matrix
    exponentials), with margins that vary along the path."""
    from vsplan.planning.dense_check import _rise_of_any, _Segments

    scenario = load_scenario(name)
    p = plan_with_uncertainty(
        _box_points(PlanningProblem.from_scenario(scenario), 120, 4), TrackingModel.from_scenario(scenario)
    )
    problem = p.problem
    sig, t_wp = p.sigmas, p.planned_positions.copy()
    t_wp[1:-1] += np.random.default_rng(3).normal(scale=0.003, size=t_wp[1:-1].shape)
    rise = _fine_rise(problem, sig, t_wp, 101)[1].max(axis=1)  # (J,): over every row of every point
    bound = _rise_of_any(problem, _Segments.of(problem, sig, t_wp), np.arange(len(sig) - 1), t_wp)
    assert np.all(rise <= bound + 1e-12)
    assert (rise / bound).max() > 0.1  # not loose by orders of magnitude
