import numpy as np
import pytest
from reference import random_rotation

from vsplan.camera import Camera
from vsplan.planning.planner import plan
from vsplan.planning.problem import PlanningProblem
from vsplan.planning.trajectory import FeatureTrajectory, quintic
from vsplan.poses import Pose, exp_se3
from vsplan.scenario import load_scenario
from vsplan.servo import (
    damped_times,
    ibvs_velocity,
    interaction_matrix,
    point_interaction,
    saturate,
)

CAM = Camera(512, 512, 1000.0, 1000.0, 256.0, 256.0)


def _features(points_w, T_wc):
    X_c = T_wc.inverse().transform(points_w)
    return X_c[:, :2] / X_c[:, 2:], X_c[:, 2]


def test_interaction_matrix_matches_finite_differences():
    rng = np.random.default_rng(0)
    for _ in range(20):
        T_wc = Pose(random_rotation(rng), rng.normal(size=3))
        points_w = T_wc.transform(rng.uniform(-0.5, 0.5, size=(4, 3)) + np.array([0.0, 0.0, 2.0]))
        xy, Z = _features(points_w, T_wc)
        v = rng.normal(size=6)
        h = 1e-6
        xy_plus, _ = _features(points_w, T_wc @ exp_se3(v * h))
        xy_minus, _ = _features(points_w, T_wc @ exp_se3(-v * h))
        np.testing.assert_allclose(
            (xy_plus - xy_minus).ravel() / (2 * h), point_interaction(xy, Z) @ v, atol=1e-6
        )


def _jacobian_fd(points_w, T_wc, h=1e-6):
    """d xy / d v (2N, 6) by central differences of the projection, one twist axis at a time."""
    columns = []
    for axis in np.eye(6):
        plus, _ = _features(points_w, T_wc @ exp_se3(axis * h))
        minus, _ = _features(points_w, T_wc @ exp_se3(-axis * h))
        columns.append((plus - minus).ravel() / (2 * h))
    return np.column_stack(columns)


def test_interaction_kinds_match_finite_differences_at_their_poses():
    """``current`` is the Jacobian of the projection at the current pose, ``desired`` at the
    desired pose, ``mean`` their average: each against finite differences of the projection."""
    rng = np.random.default_rng(1)
    points_w = rng.uniform(-0.3, 0.3, size=(5, 3))
    T_now = Pose(random_rotation(rng), [0.0, 0.0, 0.0])
    T_now = Pose(T_now.R, points_w.mean(axis=0) - 1.5 * T_now.R[:, 2])  # 1.5 m in front
    T_star = T_now @ exp_se3([0.1, -0.05, 0.2, 0.1, 0.05, -0.3])
    xy, Z = _features(points_w, T_now)
    xy_s, Z_s = _features(points_w, T_star)
    J_now, J_star = _jacobian_fd(points_w, T_now), _jacobian_fd(points_w, T_star)
    assert np.abs(J_now - J_star).max() > 0.05  # the two poses really differ
    kinds = {"current": J_now, "desired": J_star, "mean": 0.5 * (J_now + J_star)}
    for kind, J in kinds.items():
        np.testing.assert_allclose(interaction_matrix(kind, xy, Z, xy_s, Z_s), J, atol=1e-6, err_msg=kind)


def test_ibvs_decreases_the_error_exponentially():
    # Small loop with the exact projection: the error should shrink as exp(-lambda t).
    rng = np.random.default_rng(2)
    points_w = rng.uniform(-0.3, 0.3, size=(4, 3))
    T_star = Pose(np.eye(3), [0.0, 0.0, -2.0])
    s_star, Z_star = _features(points_w, T_star)
    T = T_star @ exp_se3([0.05, -0.03, 0.1, 0.05, -0.04, 0.08])
    lambda_, dt = 2.0, 0.001
    e0 = np.linalg.norm(_features(points_w, T)[0] - s_star)
    for _ in range(500):  # 0.5 s
        s, Z = _features(points_w, T)
        L = interaction_matrix("current", s, Z, s_star, Z_star)
        T = T @ exp_se3(ibvs_velocity(s.ravel(), s_star.ravel(), L, lambda_) * dt)
    e1 = np.linalg.norm(_features(points_w, T)[0] - s_star)
    assert e1 / e0 == pytest.approx(np.exp(-lambda_ * 0.5), rel=0.05)


def test_feed_forward_tracks_a_moving_target_without_lag():
    points_w = np.array([[0.2, 0.2, 0.0], [-0.2, 0.2, 0.0], [-0.2, -0.2, 0.0], [0.1, -0.2, 0.1]])
    v_ref = np.array([0.1, 0.05, 0.0, 0.0, 0.0, 0.2])  # the desired camera moves with this twist
    T_ref = Pose(np.eye(3), [0.0, 0.0, -1.5])
    dt = 0.002
    errors = {}
    for feed_forward in (False, True):
        T, T_s = T_ref, T_ref
        for _ in range(1000):
            s, Z = _features(points_w, T)
            s_s, _ = _features(points_w, T_s)
            s_next, _ = _features(points_w, T_s @ exp_se3(v_ref * dt))
            ds = (s_next - s_s).ravel() / dt if feed_forward else None
            v = ibvs_velocity(s.ravel(), s_s.ravel(), point_interaction(s, Z), 4.0, ds)
            T, T_s = T @ exp_se3(v * dt), T_s @ exp_se3(v_ref * dt)
        errors[feed_forward] = np.abs(_features(points_w, T)[0] - _features(points_w, T_s)[0]).max() * 1000.0
    assert errors[False] > 5.0  # px: classic IBVS lags
    assert errors[True] < 0.05


def test_saturate_keeps_direction():
    v = np.array([3.0, 0.0, 4.0, 0.0, 0.2, 0.0])
    out = saturate(v, 1.0, 1.0)
    np.testing.assert_allclose(out, v / 5.0)
    np.testing.assert_array_equal(saturate(v * 0.01, 1.0, 1.0), v * 0.01)
    assert np.linalg.norm(saturate([0, 0, 0, 2.0, 0, 0], 1.0, 0.5)[3:]) == pytest.approx(0.5)


def test_quintic_timing():
    q, dq = quintic(np.array([0.0, 0.5, 1.0]))
    np.testing.assert_allclose(q, [0.0, 0.5, 1.0])
    np.testing.assert_allclose(dq, [0.0, 1.875, 0.0])
    tau = np.linspace(0, 1, 1001)
    np.testing.assert_allclose(np.gradient(quintic(tau)[0], tau), quintic(tau)[1], atol=2e-3)


@pytest.fixture(scope="module")
def paper_trajectory():
    scenario = load_scenario("paper")
    p = plan(PlanningProblem.from_scenario(scenario))
    uv0, _ = scenario.camera.project(scenario.target_points_world, scenario.T_wc_initial)
    uv1, _ = scenario.camera.project(scenario.target_points_world, scenario.T_wc_desired)
    offset = np.array([0.3, -0.2])  # features measured slightly off the model's projection
    traj = FeatureTrajectory.from_plan(
        p,
        planned=True,
        camera=scenario.camera,
        waypoint_period_s=0.04,
        uv_start=uv0 + offset,
        uv_end=uv1 - offset,
    )
    return scenario, p, traj, uv0 + offset, uv1 - offset


def test_trajectory_timing_and_endpoints(paper_trajectory):
    scenario, p, traj, uv_start, uv_end = paper_trajectory
    steps = np.linalg.norm(p.problem.straight.P0) / scenario.step
    assert traj.duration == pytest.approx(steps * 0.04)
    np.testing.assert_allclose(traj.at(0.0)[0], uv_start, atol=1e-9)
    np.testing.assert_allclose(traj.at(traj.duration)[0], uv_end, atol=1e-9)
    np.testing.assert_allclose(traj.at(traj.duration + 5.0)[0], uv_end, atol=1e-9)
    np.testing.assert_allclose(traj.at(0.0)[1], 0.0, atol=1e-9)  # starts at rest


def test_trajectory_derivative_matches_finite_differences(paper_trajectory):
    _, _, traj, _, _ = paper_trajectory
    h = 1e-4
    for t in np.linspace(0.3, traj.duration - 0.3, 17):
        fd = (traj.at(t + h)[0] - traj.at(t - h)[0]) / (2 * h)
        np.testing.assert_allclose(traj.at(t)[1], fd, rtol=2e-3, atol=2e-2)


def test_a_trajectory_replanned_midway_starts_at_the_measured_features_and_keeps_the_time():
    p = plan(PlanningProblem.from_scenario(load_scenario("paper")))
    uv, _ = p.problem.camera.project_batch(p.problem.points_w, *p.poses(np.array([0.0, 1.0])))
    whole = FeatureTrajectory(p, True, p.problem.camera, 10.0, uv[0], uv[1])
    start = 4.0
    later = FeatureTrajectory(p, True, p.problem.camera, 10.0, uv[0] + 5.0, uv[1], start_s=start)
    q0, _ = quintic(start / 10.0)
    for t in (start, 5.0, 7.5, 10.0):
        sigma, dsigma = later.progress(t)
        q, dq = quintic(t / 10.0)
        assert sigma == pytest.approx((q - q0) / (1.0 - q0), abs=1e-12)
        assert dsigma * (1.0 - q0) == pytest.approx(dq / 10.0, abs=1e-12)  # the speed goes on as it was
    np.testing.assert_allclose(later.at(start)[0], uv[0] + 5.0, atol=1e-9)  # from the features measured then
    np.testing.assert_allclose(later.at(10.0)[0], uv[1], atol=1e-9)  # to the desired image, at T
    assert later.progress(2.0)[0] == 0.0  # before its start: at its start
    np.testing.assert_allclose(whole.progress(start)[0], q0)


def test_waypoints_time_law_is_stretched_only_past_the_speed_limits(paper_trajectory):
    """The paper's duration where its peak speeds are within the servo's limits (here a linear
    limit of 1 m/s: this plan asks 0.48 m/s of the centre at most, see tests/test_timing.py for the
    default 0.5); a rotation that turns 6 rad more is given the time its peak angular speed
    needs (0.95 of the limit), measured by finite differences of the trajectory's rotation."""
    import itertools
    from dataclasses import replace

    from vsplan.rotation_path import KeyedRotation
    from vsplan.rotations import exp_so3, log_so3

    scenario, p, _, uv_start, uv_end = paper_trajectory
    servo = replace(scenario.servo, max_linear_speed=1.0)
    kw = dict(planned=True, camera=scenario.camera, servo=servo, uv_start=uv_start, uv_end=uv_end)
    paper = FeatureTrajectory.timed(p, **kw)
    steps = np.linalg.norm(p.problem.straight.P0) / scenario.step
    assert paper.law is None
    assert paper.duration == pytest.approx(steps * servo.waypoint_period_s)
    # The same path with the camera rolled a full turn and back about its axis on the way.
    sig = np.linspace(0.0, 1.0, 41)
    R = p.problem.straight.rotation(sig) @ exp_so3(np.outer(np.sin(np.pi * sig) * 3.0, [0.0, 0.0, 1.0]))
    rolled = replace(p, problem=replace(p.problem, adapted_rotation=KeyedRotation(sig, R)))
    traj = FeatureTrajectory.timed(rolled, **kw)
    assert traj.duration > 1.15 * paper.duration
    t = np.linspace(0.0, traj.duration, 20001)
    s, _ = traj.progress(t)
    R_t = rolled.rotation_path().rotation(s)
    w = np.array([np.linalg.norm(log_so3(a.T @ b)) for a, b in itertools.pairwise(R_t)]) / np.diff(t)
    assert w.max() <= 0.95 * servo.max_angular_speed * (1 + 1e-3)
    assert w.max() >= 0.9 * servo.max_angular_speed


def test_damped_feedback_is_the_filtered_svd_solution_and_the_pseudo_inverse_at_zero():
    """``(L^T L + mu^2 I)^-1 L^T e`` against the singular value decomposition (each component
    filtered by ``sigma / (sigma^2 + mu^2)``), bounded by ``|e| / (2 mu)``; with ``damping = 0``
    the law is the pseudo-inverse's, and the damping shrinks only the weak directions."""
    rng = np.random.default_rng(4)
    for _ in range(20):
        xy, Z = rng.uniform(-0.3, 0.3, (4, 2)), rng.uniform(0.5, 3.0, 4)
        L, e = point_interaction(xy, Z), rng.normal(scale=1e-3, size=8)
        U, S, Vt = np.linalg.svd(L, full_matrices=False)
        for mu in (0.01, 0.1):
            x = damped_times(L, e, mu)
            np.testing.assert_allclose(x, Vt.T @ (S / (S**2 + mu**2) * (U.T @ e)), rtol=1e-9, atol=1e-15)
            assert np.linalg.norm(x) <= np.linalg.norm(e) / (2 * mu) + 1e-15
            strong = Vt[0] @ x, Vt[0] @ np.linalg.pinv(L) @ e  # the best-seen direction
            np.testing.assert_allclose(strong[0], strong[1] * S[0] ** 2 / (S[0] ** 2 + mu**2), rtol=1e-9)
        np.testing.assert_allclose(
            ibvs_velocity(e, np.zeros(8), L, 4.0, damping=0.0),
            -4.0 * np.linalg.pinv(L) @ e,
            rtol=1e-9,
            atol=1e-15,
        )
