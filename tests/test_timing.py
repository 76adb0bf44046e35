"""The limits time law (``[servo] timing = "limits"``): the analytic case, the limits it keeps,
and episodes that follow it."""

from dataclasses import replace

import numpy as np
import pytest

from vsplan.errors import InputError
from vsplan.planning.planner import plan
from vsplan.planning.problem import PlanningProblem
from vsplan.planning.timing import TIME_LAW_SHARE, limits_time_law, quintic, quintic_inverse
from vsplan.planning.trajectory import SPEED_SHARE, FeatureTrajectory
from vsplan.planning.uncertainty import plan_scenario
from vsplan.poses import Pose
from vsplan.rotations import exp_so3
from vsplan.scenario import load_scenario
from vsplan_sim.episode import run_episode, summary


def backward(paper, length):
    """`paper`'s initial view moved back along its optical axis by ``length`` [m], rotation
    kept: a straight translation that no constraint bends (the image only shrinks)."""
    T0 = paper.T_wc_initial
    T1 = Pose(T0.R, T0.t + T0.R @ np.array([0.0, 0.0, -length]))
    return plan(PlanningProblem.from_scenario(paper, T_wc_initial=T0, T_wc_desired=T1))


@pytest.mark.parametrize("length", [0.05, 0.3, 1.0])
def test_a_straight_translation_takes_the_bang_coast_bang_time(length):
    """Accelerate at a_max to the speed share of v_max, coast, brake (or, short, accelerate
    and brake at once): T = L / v + v / a, or 2 sqrt(L / a) when L < v^2 / a."""
    p = backward(load_scenario("paper"), length)
    assert not p.corrected.any()  # straight, nothing bent
    v, a = TIME_LAW_SHARE * 0.5, 1.0
    expected = length / v + v / a if length >= v * v / a else 2.0 * np.sqrt(length / a)
    law = limits_time_law(p, 0.5, 1.0, a, 2.0)
    assert law.duration == pytest.approx(expected, rel=0.01)


def test_the_law_keeps_the_limits_and_starts_and_ends_at_rest():
    """On `paper`'s smooth plan: sampled every ms, the camera's speed stays within the share
    of the speed limits and its accelerations (finite differences of the positions) within
    the acceleration limits (over a control period), to 1 %; progress rises from 0 to 1, at
    rest at both ends."""
    paper = load_scenario("paper")
    p = plan_scenario(replace(paper, planner_method="path"))
    v_max, w_max, a_max, alpha_max = 0.5, 1.0, 1.0, 2.0
    law = limits_time_law(p, v_max, w_max, a_max, alpha_max)
    t = np.linspace(0.0, law.duration, int(law.duration / 1e-3) + 1)
    sigma, rate = law.progress(t)
    assert sigma[0] == 0.0 and sigma[-1] == pytest.approx(1.0) and np.all(np.diff(sigma) >= -1e-12)
    assert rate[0] == 0.0 and rate[-1] == pytest.approx(0.0, abs=1e-9)
    _, c = p.poses(sigma)
    dt = t[1] - t[0]
    speed = np.linalg.norm(np.diff(c, axis=0), axis=1) / dt
    # within 1 %: the limits hold at the grid points, the path's slope changes between them
    assert speed.max() <= TIME_LAW_SHARE * v_max * 1.01
    # accelerations over a control period (10 ms; over 1 ms a polyline's corners show, 0.8 deg)
    _, c_10 = p.poses(law.progress(t[::10])[0])
    accel = np.linalg.norm(np.diff(c_10, n=2, axis=0), axis=1) / (10 * dt) ** 2
    assert accel.max() <= a_max * 1.01
    theta = p.problem.straight.angle(np.array([0.0]), np.array([1.0]))[0]
    assert (theta * rate).max() <= TIME_LAW_SHARE * w_max * 1.01
    assert speed.max() > 0.9 * TIME_LAW_SHARE * v_max or accel.max() > 0.9 * a_max  # a limit binds
    traj = FeatureTrajectory.timed(
        p, planned=True, camera=paper.camera, servo=replace(paper.servo, timing="limits"),
        uv_start=np.zeros((4, 2)), uv_end=np.zeros((4, 2)),
    )  # fmt: skip
    assert traj.duration == law.duration
    assert traj.progress(np.array([law.duration]))[0][0] == pytest.approx(1.0)


def test_corners_slow_the_papers_path_down():
    """The paper's path has corners (a large c''): the same limits take it longer than the
    smooth path."""
    paper = load_scenario("paper")
    waypoint, path = (plan_scenario(replace(paper, planner_method=m)) for m in ("waypoint", "path"))
    slow, fast = (limits_time_law(p, 0.5, 1.0, 1.0, 2.0).duration for p in (waypoint, path))
    assert slow > fast


def test_an_episode_on_the_limits_law_is_shorter_and_keeps_the_margin():
    """`paper`, projection sensor: the smooth path on the limits law converges in about 60 %
    of the steps of the waypoints timing (623 against 1008), keeping 20 px."""
    paper = load_scenario("paper")
    fast = replace(paper, planner_method="path", servo=replace(paper.servo, timing="limits"))
    f = summary(run_episode(fast, "planned", sensor="projection"))
    slow = summary(run_episode(paper, "planned", sensor="projection"))
    assert f["status"] == slow["status"] == "converged"
    assert f["min_margin_px"]["true"] >= 20.0
    assert f["steps"] < 0.7 * slow["steps"]
    assert f["trajectory_duration_s"] == pytest.approx(plan_and_law_duration(fast), rel=1e-9)


def plan_and_law_duration(scenario):
    p = plan_scenario(scenario)
    s = scenario.servo
    return limits_time_law(p, s.max_linear_speed, s.max_angular_speed, s.max_linear_acceleration,
                           s.max_angular_acceleration).duration  # fmt: skip


def test_bad_timing_settings_are_named():
    with pytest.raises(InputError, match=r"servo\.timing = 'fast': expected one of waypoints, limits"):
        load_scenario("paper", {"servo.timing": "fast"})
    with pytest.raises(InputError, match=r"servo\.max_linear_acceleration = 0: expected a positive number"):
        load_scenario("paper", {"servo.max_linear_acceleration": 0})


def test_a_rotation_only_path_is_timed_by_the_angular_limits():
    """A turn on the spot about the optical axis by 1 rad: the angular speed share and the
    angular acceleration decide, T = theta / w + w / alpha."""
    paper = load_scenario("paper")
    T0 = paper.T_wc_initial @ Pose(np.eye(3), np.array([0.0, 0.0, -1.0]))  # back 1 m: a small image
    T1 = T0 @ Pose(exp_so3(np.array([0.0, 0.0, 1.0])), np.zeros(3))
    p = plan(PlanningProblem.from_scenario(paper, T_wc_initial=T0, T_wc_desired=T1))
    assert not p.corrected.any() and np.ptp(p.planned_positions, axis=0).max() < 1e-12
    w, alpha = TIME_LAW_SHARE * 1.0, 2.0
    assert limits_time_law(p, 0.5, 1.0, 1.0, alpha).duration == pytest.approx(1.0 / w + w / alpha, rel=0.01)


def test_a_turned_rotation_is_timed_at_its_own_rate():
    """``rail_roll``'s plan turns the camera (``[planner] rotation = "adapt"``): the rotation
    rate between keys varies, and the law keeps the angular speed and acceleration limits on the
    rotation as planned, measured by the angle between the rotations 1 ms apart."""
    p = plan_scenario(load_scenario("rail_roll"))
    assert p.problem.adapted_rotation is not None
    v_max, w_max, a_max, alpha_max = 0.5, 0.2, 1.0, 0.5  # slow turns: the rotation limits bind
    law = limits_time_law(p, v_max, w_max, a_max, alpha_max)
    t = np.linspace(0.0, law.duration, int(law.duration / 1e-3) + 1)
    R, _ = p.poses(law.progress(t)[0])
    turn = np.arccos(np.clip((np.trace(np.swapaxes(R[:-1], 1, 2) @ R[1:], axis1=1, axis2=2) - 1) / 2, -1, 1))
    w = turn / (t[1] - t[0])
    assert w.max() <= TIME_LAW_SHARE * w_max * 1.01
    assert w.max() > 0.9 * TIME_LAW_SHARE * w_max  # it binds
    # the geodesic's constant rate would be the wrong law: the turned rotation is faster in places
    theta = p.problem.straight.angle(np.array([0.0]), np.array([1.0]))[0]
    assert p.rotation_path().rate(law.sigma).max() > 1.05 * theta


def test_quintic_inverse_gives_the_time_of_each_progress():
    """``q(quintic_inverse(sigma)) = sigma`` to rounding, also within 1e-18 of either end, and
    ``quintic_inverse(q(tau)) = tau`` (to 1e-7 where ``q`` is flat, at the ends)."""
    ends = np.logspace(-18, 0, 400)
    sigma = np.concatenate([np.linspace(0.0, 1.0, 10001), ends, 1.0 - ends])
    assert np.abs(quintic(quintic_inverse(sigma))[0] - sigma).max() <= 4e-15
    tau = np.linspace(0.0, 1.0, 10001)
    assert np.abs(quintic_inverse(quintic(tau)[0]) - tau).max() <= 1e-7
    assert quintic_inverse(np.array([0.0, 0.5, 1.0])).tolist() == [0.0, 0.5, 1.0]


def _centre_speed(p, traj, dt=5e-4):
    """The camera centre's speed [m/s] along ``traj`` (of plan ``p``), by finite differences."""
    t = np.arange(0.0, traj.duration + dt / 2, dt)
    _, c = p.poses(traj.progress(t)[0])
    return t[:-1], np.linalg.norm(np.diff(c, axis=0), axis=1) / dt


def _waypoints_trajectory(p, scenario, **servo):
    z = np.zeros((len(p.problem.points_w), 2))
    return FeatureTrajectory.timed(
        p, planned=True, camera=scenario.camera, servo=replace(scenario.servo, **servo), uv_start=z, uv_end=z
    )


def test_the_waypoints_law_is_the_quintic_but_where_the_centre_would_pass_the_speed_limit():
    """`paper`'s plan asks 0.49 m/s of the centre at the quintic's peak, more than the share
    of the 0.5 m/s limit: sampled every 0.5 ms, the law keeps it within that share and reaches
    it; before the quintic first passes it, the progress is the quintic's, and after the last
    time it does, the quintic's delayed by the time added (to 3e-5: the grid's times are within
    0.1 ms of the quintic's). With a 1 m/s limit the law is the quintic itself, over the paper's
    duration."""
    paper = load_scenario("paper")
    p = plan_scenario(paper)
    quintic_only = _waypoints_trajectory(p, paper, max_linear_speed=1.0)
    assert quintic_only.law is None
    T = quintic_only.duration
    cap = SPEED_SHARE * paper.servo.max_linear_speed
    t_q, v_q = _centre_speed(p, quintic_only)
    over = t_q[v_q > cap]
    assert 0.9 * T > over.max() > over.min() > 0.1 * T  # the quintic passes it near its peak
    slowed = _waypoints_trajectory(p, paper)
    assert slowed.law is not None
    delay = slowed.duration - T
    assert 0.0 < delay < 0.01 * T
    _, v = _centre_speed(p, slowed)
    assert cap * 0.999 <= v.max() <= cap * (1.0 + 1e-9)
    before = np.linspace(0.0, over.min(), 2001)
    assert np.abs(slowed.progress(before)[0] - quintic(before / T)[0]).max() <= 3e-5
    after = np.linspace(over.max() + delay, slowed.duration, 2001)
    assert np.abs(slowed.progress(after)[0] - quintic((after - delay) / T)[0]).max() <= 3e-5


def test_a_jump_of_the_centres_is_run_at_the_speed_limit():
    """`paper`'s plan with its centres moved 0.3 m sideways from the middle waypoint on: the
    quintic would run that segment at over 10 m/s; the slowed law runs it at the speed limit's
    share, taking ``length / v`` where the quintic took ``T (tau_b - tau_a)``: the duration
    grows by the difference over the same plan without the jump (to 1 ms), and the speed stays
    within the share everywhere."""
    paper = load_scenario("paper")
    p = plan_scenario(paper)
    c = p.planned_positions.copy()
    k = len(c) // 2
    c[k:] += np.array([0.3, 0.0, 0.0])
    jumped = replace(p, planned_positions=c)
    T = _waypoints_trajectory(jumped, paper, max_linear_speed=100.0).duration
    assert _centre_speed(jumped, _waypoints_trajectory(jumped, paper, max_linear_speed=100.0))[1].max() > 10.0
    slowed = _waypoints_trajectory(jumped, paper)
    cap = SPEED_SHARE * paper.servo.max_linear_speed
    assert _centre_speed(jumped, slowed)[1].max() <= cap * (1.0 + 1e-9)
    length = np.linalg.norm(c[k] - c[k - 1])
    tau_a, tau_b = quintic_inverse(p.sigmas[[k - 1, k]])
    expected = length / cap - T * (tau_b - tau_a)
    added = slowed.duration - _waypoints_trajectory(p, paper).duration
    assert added == pytest.approx(expected, abs=1e-3)


def test_time_at_inverts_the_progress_of_a_law():
    """``TimeLaw.time_at`` against ``progress`` on the limits law of `paper`'s plan and on the
    slowed quintic of a plan whose centres jump (rate jumps at its waypoints): the time of each
    sampled progress back to 1e-9 s and the rate to 1e-9 of the largest."""
    paper = load_scenario("paper")
    p = plan_scenario(paper)
    c = p.planned_positions.copy()
    c[len(c) // 2 :] += np.array([0.3, 0.0, 0.0])
    jumped = _waypoints_trajectory(replace(p, planned_positions=c), paper).law
    for law in (limits_time_law(p, 0.5, 1.0, 1.0, 2.0), jumped):
        t = np.linspace(0.0, law.duration, 3001)[1:-1]
        sigma, rate = law.progress(t)
        t_back, rate_back = law.time_at(sigma)
        np.testing.assert_allclose(t_back, t, atol=1e-9)
        np.testing.assert_allclose(rate_back, rate, atol=1e-9 * rate.max())


def test_a_replanned_trajectory_keeps_the_remaining_share_and_is_slowed_only_past_the_limit():
    """A plan made 4 s into `paper`'s episode runs over the share of the episode's law that
    remains (here `paper`'s whole plan again, so faster than at first): with a limit it stays
    within (1 m/s), the progress is that share exactly, for the quintic and for the slowed law
    alike. With the default limit it is slowed; with its centres moved 0.3 m sideways from the
    middle waypoint on, it stays within the limit's share (sampled every 0.5 ms), starts at
    progress 0 then, and ends later than without the jump by the jump's time at that speed
    minus the time the segment took before (to 1 ms)."""
    paper = load_scenario("paper")
    p = plan_scenario(paper)
    z = np.zeros((4, 2))
    kw = dict(camera=paper.camera, uv_start=z, uv_end=z, start_s=4.0)
    fast = replace(paper.servo, max_linear_speed=1.0)
    episode = _waypoints_trajectory(p, paper, max_linear_speed=1.0)  # the quintic
    slowed_episode = _waypoints_trajectory(p, paper)  # the slowed quintic
    t = np.linspace(4.0, episode.duration, 2001)
    for base, servo in ((episode, fast), (slowed_episode, fast)):
        again = FeatureTrajectory.replanned(p, servo=servo, duration=base.duration, law=base.law, **kw)
        assert again.duration == base.duration and again.law is base.law
        q, q0 = base.progress(t)[0], base.progress(np.array([4.0]))[0]
        np.testing.assert_allclose(again.progress(t)[0], (q - q0) / (1.0 - q0), atol=1e-12)
    c = p.planned_positions.copy()
    k = len(c) // 2
    c[k:] += np.array([0.3, 0.0, 0.0])
    jumped = replace(p, planned_positions=c)
    cap = SPEED_SHARE * paper.servo.max_linear_speed
    length = np.linalg.norm(c[k] - c[k - 1])
    for base in (episode, slowed_episode):
        args = dict(servo=paper.servo, duration=base.duration, law=base.law, **kw)
        before, new = (FeatureTrajectory.replanned(plan, **args) for plan in (p, jumped))
        assert new.law is not None and new.progress(np.array([4.0]))[0][0] == 0.0
        t_s = np.arange(4.0, new.duration, 5e-4)
        _, centres = jumped.poses(new.progress(t_s)[0])
        speed = np.linalg.norm(np.diff(centres, axis=0), axis=1) / 5e-4
        assert cap * 0.99 <= speed.max() <= cap * (1.0 + 1e-6)
        took = np.diff(before.law.time_at(p.sigmas[[k - 1, k]])[0])[0]
        assert new.duration - before.duration == pytest.approx(length / cap - took, abs=1e-3)
