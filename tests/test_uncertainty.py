"""Margins from stated uncertainty (vsplan.planning.uncertainty): the bound, the planner, the closed loop."""

import itertools
from dataclasses import replace
from importlib import resources

import numpy as np
import pytest
from reference import random_rotation

from vsplan.camera import Camera
from vsplan.errors import InfeasibleError, InputError
from vsplan.planning.planner import plan
from vsplan.planning.problem import MarginProfile, PlanningProblem
from vsplan.planning.result import dense_samples, path_poses
from vsplan.planning.trajectory import FeatureTrajectory
from vsplan.planning.uncertainty import (
    SETTLED_PX,
    TrackingModel,
    _worst_at_vertices,
    margin_profile,
    plan_scenario,
    plan_with_uncertainty,
    planned_trajectory,
    tracking_bound,
    worst_velocity_error,
)
from vsplan.poses import Pose, exp_se3
from vsplan.scenario import ServoSettings, load_scenario
from vsplan.servo import point_interaction
from vsplan.servo.interaction import image_velocity
from vsplan_sim.episode import controller_camera, run_episode, summary

CAM = Camera(640, 480, 600.0, 560.0, 330.0, 235.0, 1.5)


#: The loop of the hand-built models: gain 4 /s, 10 ms period, 40 ms per waypoint, no feature
#: filter (observer gain 1).
SERVO = ServoSettings(gain=4.0, dt=0.01, waypoint_period_s=0.04, feature_filter_gain=1.0)


def _uv(camera, points_w, T_wc):
    uv, _ = camera.project(points_w, T_wc)
    return uv


def test_image_velocity_matches_finite_differences_of_the_projection():
    rng = np.random.default_rng(0)
    for _ in range(20):
        T_wc = Pose(random_rotation(rng), rng.normal(size=3))
        points_w = T_wc.transform(rng.uniform(-0.5, 0.5, size=(5, 3)) + np.array([0.0, 0.0, 2.5]))
        uv, Z = CAM.project(points_w, T_wc)
        v, h = rng.normal(size=6), 1e-6
        fd = (_uv(CAM, points_w, T_wc @ exp_se3(v * h)) - _uv(CAM, points_w, T_wc @ exp_se3(-v * h))) / (
            2 * h
        )
        np.testing.assert_allclose(image_velocity(CAM, uv[None], Z[None], v[None])[0], fd, atol=1e-4)


@pytest.mark.parametrize("skew", [1.5, 0.0])
def test_the_worst_case_covers_sampled_cameras_and_depths(skew):
    """Real cameras with fx, fy, cx, cy each off by up to 5 % and depths each off by up to the
    depth bound, drawn at random and at the corners: |f| never exceeds the worst case, which
    one of them nearly reaches (with skew, at the 16 cameras; without, by the separated terms)."""
    cam = replace(CAM, skew=skew)
    rng = np.random.default_rng(1)
    d_c, d_z = 0.05, TrackingModel(SERVO, 0.05, 0.1).depth_error_bound
    for _ in range(10):
        T_wc = Pose(random_rotation(rng), rng.normal(size=3))
        points_w = T_wc.transform(rng.uniform(-0.4, 0.4, size=(4, 3)) + np.array([0.0, 0.0, 2.0]))
        uv, Z = cam.project(points_w, T_wc)
        duv = rng.normal(scale=30.0, size=(4, 2))  # desired feature speeds [px/s]
        xy = cam.xy_from_uv(uv)
        v_ff = np.linalg.pinv(point_interaction(xy, Z)) @ (cam.xy_from_uv(uv + duv) - xy).ravel()
        bound = worst_velocity_error(cam, uv[None], Z[None], duv[None], v_ff[None], d_c, d_z)[0]
        corners, reached = np.array(list(itertools.product((-1.0, 1.0), repeat=8))), 0.0
        for e in np.concatenate([corners, rng.uniform(-1.0, 1.0, size=(500, 8))]):
            real = replace(
                cam,
                **{
                    k: getattr(cam, k) * (1 + d_c * x)
                    for k, x in zip(("fx", "fy", "cx", "cy"), e[:4], strict=True)
                },
            )
            Z_real = Z / (1.0 + d_z * e[4:])  # 1 / Z_real = (1 + error) / Z
            f = np.abs(image_velocity(real, uv[None], Z_real[None], v_ff[None])[0] - duv)
            assert np.all(f <= bound * (1 + 1e-6) + 1e-9), (f / bound).max()
            reached = max(reached, (f / bound).max())
        assert reached > 0.999  # a corner attains it


def test_the_separated_worst_case_equals_the_16_cameras():
    """Without skew, the worst case from the separated terms is the largest of the 16 vertex
    cameras' (evaluated whole, the general path), to rounding, on random features, depths,
    speeds and twists."""
    rng = np.random.default_rng(2)
    cam = replace(CAM, skew=0.0)
    S, N = 300, 5
    uv = rng.uniform(0.0, 640.0, (S, N, 2))
    Z = rng.uniform(0.4, 4.0, (S, N))
    duv, v = rng.normal(scale=40.0, size=(S, N, 2)), rng.normal(scale=0.3, size=(S, 6))
    fast = worst_velocity_error(cam, uv, Z, duv, v, 0.05, 0.155)
    np.testing.assert_allclose(
        fast, _worst_at_vertices(cam, uv, Z, duv, v, 0.05, 0.155), rtol=1e-12, atol=1e-9
    )


def _paper_problem(**overrides):
    return PlanningProblem.from_scenario(load_scenario("paper", overrides))


def test_sample_equals_at():
    p = plan(_paper_problem())
    uv, _ = p.problem.camera.project_batch(p.problem.points_w, *p.poses(np.array([0.0, 1.0])))
    traj = FeatureTrajectory.from_plan(
        p,
        planned=True,
        camera=p.problem.camera,
        waypoint_period_s=0.04,
        uv_start=uv[0] + 3.0,
        uv_end=uv[1] - 2.0,
    )
    t = np.array([0.0, 0.7, 3.3, traj.duration / 2, traj.duration])
    uv_s, duv_s, Z_s = traj.sample(t)
    for k, tk in enumerate(t):
        a, b, c = traj.at(float(tk))
        np.testing.assert_allclose(uv_s[k], a, atol=1e-9)
        np.testing.assert_allclose(duv_s[k], b, atol=1e-6)
        np.testing.assert_allclose(Z_s[k], c, atol=1e-12)
    np.testing.assert_allclose(uv_s[0], uv[0] + 3.0, atol=1e-9)  # the offsets: measured at the ends
    np.testing.assert_allclose(uv_s[-1], uv[1] - 2.0, atol=1e-9)


def test_no_uncertainty_and_no_offset_give_no_margin():
    p = plan(_paper_problem())
    uv, _ = p.problem.camera.project_batch(p.problem.points_w, *p.poses(np.array([0.0, 1.0])))
    traj = FeatureTrajectory.from_plan(
        p, planned=True, camera=p.problem.camera, waypoint_period_s=0.04, uv_start=uv[0], uv_end=uv[1]
    )
    prof = margin_profile(traj, TrackingModel(SERVO, 0.0, 0.0))
    assert prof.largest.max() < 1e-3  # the feed-forward twist moves the features exactly
    with_noise = margin_profile(traj, TrackingModel(SERVO, 0.0, 0.0, noise_px=1.0, teaching_frames=25))
    np.testing.assert_allclose(with_noise.extra, prof.extra + 3.0 * (0.2 + np.sqrt(0.02)), atol=1e-12)
    uncertain = margin_profile(traj, TrackingModel(SERVO, 0.05, 0.1))
    assert uncertain.largest.min() > 1.0  # features move fast on paper: px of tracking error
    assert np.all(uncertain.extra[0] == 0.0)  # at rest at the start; at the end, decayed
    assert np.all(uncertain.extra[-1] < 0.1 * uncertain.largest)


def test_the_planner_keeps_a_margin_profile_at_waypoints_and_between_them():
    base = _paper_problem()
    sigma = np.linspace(0.0, 1.0, 101)
    extra = np.stack([12.0 * np.sin(np.pi * sigma) ** 2, 6.0 * np.sin(np.pi * sigma)], axis=1)
    problem = replace(base, margin_profile=MarginProfile(sigma, extra))
    p = plan(problem)
    s, cam = problem.settings, problem.camera
    seg, lam = dense_samples(problem, p.sigmas, p.positions())
    where = np.concatenate([p.sigmas[1:-1], p.sigmas[seg] + lam * (p.sigmas[seg + 1] - p.sigmas[seg])])
    inside = (where > 0.05) & (where < 0.95)  # the ends may sit between margin and planning margin
    R, t = path_poses(problem.rotation_path, p.sigmas, p.positions(), where[inside])
    uv, _ = cam.project_batch(problem.points_w, R, t)
    need = problem.margin_profile.at(where[inside])
    u_margin = np.minimum(uv[..., 0], cam.width - uv[..., 0]).min(axis=1)
    v_margin = np.minimum(uv[..., 1], cam.height - uv[..., 1]).min(axis=1)
    tol = 0.05  # the dense check's allowance, 0.02 px, and the interpolation between samples
    assert np.all(u_margin >= s.planning_margin_u_px + need[:, 0] - tol)
    assert np.all(v_margin >= s.planning_margin_v_px + need[:, 1] - tol)
    plain = plan(base)  # and the profile really moved the path
    assert (
        np.abs(p.positions()[len(p.positions()) // 2] - plain.positions()[len(plain.positions()) // 2]).max()
        > 0.01
    )


def test_plan_with_uncertainty_keeps_the_margins_derived_from_itself():
    scenario = load_scenario("paper")
    model = TrackingModel.from_scenario(scenario)
    p = plan_with_uncertainty(PlanningProblem.from_scenario(scenario), model)
    uv, _ = p.problem.camera.project_batch(p.problem.points_w, *p.poses(np.array([0.0, 1.0])))
    traj = FeatureTrajectory.timed(
        p, planned=True, camera=p.problem.camera, servo=model.servo, uv_start=uv[0], uv_end=uv[1]
    )  # the episode's: the quintic, slowed where `paper`'s centre would pass 95 % of 0.5 m/s
    assert traj.law is not None
    derived = margin_profile(traj, model)
    assert np.all(derived.extra <= p.problem.margin_profile.at(derived.sigma) + SETTLED_PX)
    assert p.problem.margin_profile.largest.max() > 3.0


def _own_excess(p, model):
    """How far the margins derived from ``p`` (the episode's trajectory) exceed those it kept [px]."""
    derived = margin_profile(planned_trajectory(p, model.servo), model)
    return max(float((derived.extra - p.problem.margin_profile.at(derived.sigma)).max()), 0.0)


def test_the_plan_says_how_far_its_own_margins_exceed_those_it_keeps(monkeypatch, capsys):
    """Settled, `paper`'s excess is at most SETTLED_PX; stopped after one round with margins (it
    needs three), the plan says by how much its own margins exceed them, and `vsplan plan` too."""
    import vsplan.planning.uncertainty
    from vsplan_cli.main import main

    scenario = load_scenario("paper")
    model = TrackingModel.from_scenario(scenario)
    settled = plan_scenario(scenario)
    assert settled.margin_excess_px == pytest.approx(_own_excess(settled, model), abs=1e-12)
    assert settled.margin_excess_px <= SETTLED_PX
    monkeypatch.setattr(vsplan.planning.uncertainty, "MAX_ROUNDS", 1)
    early = plan_scenario(scenario)
    assert early.margin_excess_px == pytest.approx(_own_excess(early, model), abs=1e-12)
    assert early.margin_excess_px > 0.5
    assert main(["plan", "paper"]) == 0
    out = capsys.readouterr().out
    assert (
        f"plans with them: this plan's own call for up to {early.margin_excess_px:.2f} px more than it keeps"
        in out
    )
    assert plan(PlanningProblem.from_scenario(scenario)).margin_excess_px is None  # no such margins


def test_when_the_margins_grow_past_a_solution_the_last_plan_that_had_one_is_kept(monkeypatch):
    """``random_rail_s3_022`` does not settle in its first rounds (its margins grow by about 1 px
    from the second round's plan to the third's). When a round's margins have no solution, the
    plan returned is the last one that had one, with its own excess (it raised the round's error
    before). Where along its rounds the real scenario meets a round without solution depends on
    the fixed point's last bits (the 12th round on one OpenBLAS kernel, none in 30 on another),
    so the test makes the third round's plan the one without solution."""
    import vsplan.planning.uncertainty
    from vsplan.generate import random_scenario
    from vsplan.scenario import scenario_from_dict

    d = random_scenario(3, 22, "rail")
    scenario = scenario_from_dict(d, name=d["name"], source=d["name"])
    planned = []

    def recorded(problem):
        if len(planned) == 3:  # the plain plan and two rounds with margins had a solution
            raise InfeasibleError("no position keeps the margins", waypoint=7, groups=("visibility",))
        planned.append(plan(problem))
        return planned[-1]

    monkeypatch.setattr(vsplan.planning.uncertainty, "plan", recorded)
    p = plan_scenario(scenario)
    assert len(planned) == 3
    assert p.planned_positions is planned[-1].planned_positions
    own = _own_excess(p, TrackingModel.from_scenario(scenario))
    assert p.margin_excess_px == pytest.approx(own, abs=1e-9)  # the same quantity computed again [px]
    assert p.margin_excess_px > SETTLED_PX


def test_a_planning_margin_given_is_kept_as_given(tmp_path):
    text = (resources.files("vsplan.scenarios") / "paper.toml").read_text()
    path = tmp_path / "fixed.toml"
    path.write_text(text.replace("margin_px = 20.0\n", "margin_px = 20.0\nplanning_margin_px = 24.0\n"))
    scenario = load_scenario(path)
    assert TrackingModel.from_scenario(scenario) is None
    assert plan_scenario(scenario).problem.margin_profile is None
    assert plan_scenario(load_scenario("paper")).problem.margin_profile is not None


def test_margins_too_large_to_plan_say_which_uncertainties_they_come_from(tmp_path):
    """20 % calibration and 30 % depth uncertainty on `paper` plan (the first plan, without the
    margins, is feasible); 30 % and 40 % do not: the error names the stated uncertainties and the
    largest margins, which are those the last plan had, and how to get out of it."""
    text = (resources.files("vsplan.scenarios") / "paper.toml").read_text()
    path = tmp_path / "uncertain.toml"
    path.write_text(text.replace("depth_min_m = 0.05\n", "depth_min_m = 0.05\ncalibration_uncertainty = 0.3\n"
                                 "depth_uncertainty = 0.4\n"))  # fmt: skip
    scenario = load_scenario(path)
    plan(PlanningProblem.from_scenario(scenario))
    with pytest.raises(InfeasibleError) as caught:
        plan_scenario(scenario)
    message = str(caught.value)
    assert message.startswith("no feasible camera position at waypoint ")
    assert "for the stated uncertainties (constraints.calibration_uncertainty = 0.3, " in message
    assert "constraints.depth_uncertainty = 0.4, sensor.noise_px = 0): lower them, or set " in message
    u, v = (float(x) for x in message.split("included up to ")[1].split(" px")[0].split(" / "))
    assert u > 20.0 and v > 10.0  # far more than paper's 15.0 / 9.3 px at the defaults
    assert caught.value.groups == ("visibility",)


def test_a_model_whose_depths_may_be_off_by_100_percent_is_refused():
    TrackingModel(SERVO, 0.45, 0.37)  # (1.37)(1.45) = 1.9865: allowed
    with pytest.raises(InputError, match=r"depth_uncertainty = 0.4: expected .* off by 103%"):
        TrackingModel(SERVO, 0.45, 0.4)


@pytest.mark.parametrize("calibration, depth", [(0.05, 0.1), (-0.05, -0.1), (0.05, -0.1), (-0.03, 0.07)])
def test_the_bound_covers_the_closed_loop_tracking_error(calibration, depth):
    """Episodes with the controller's camera and depths off (within the stated 5 % and 10 %):
    at every step the real image is within the bound of s_star(t), plus 1 px of the loop's
    discretization (what the default 2 px of planning margin is for)."""
    for name in ("paper", "oblique"):
        scenario = load_scenario(
            name,
            {
                "faults.calibration_error": calibration,
                "faults.depth_error": depth,
                "sensor.type": "projection",
            },
        )
        result = run_episode(scenario, "planned")
        assert result.status == "converged"
        traj = FeatureTrajectory.timed(
            result.plan,
            planned=True,
            camera=controller_camera(scenario),
            servo=scenario.servo,
            uv_start=result.steps[0].uv_desired,
            uv_end=result.uv_star,
        )  # fmt: skip  (the episode's own trajectory: paper's time law, oblique's the limits law)
        tb = tracking_bound(traj, TrackingModel.from_scenario(scenario))
        steps = [st for st in result.steps if st.t <= traj.duration]
        k = np.minimum(
            np.round(np.array([st.t for st in steps]) / scenario.servo.dt).astype(int), len(tb.t) - 1
        )
        error = np.abs(np.array([st.uv_true - st.uv_desired for st in steps]))
        assert np.all(error <= tb.bound[k] + 1.0), float((error - tb.bound[k]).max())
        assert summary(result)["min_margin_px"]["true"] >= 20.0


def test_s_star_itself_keeps_the_planning_margin_with_offsets_from_the_measured_images():
    """The measured images differ from the projections (calibration, pose estimates): the
    trajectory s_star(t) = projection + fading offset must keep the margin it promises."""
    scenario = load_scenario("paper")
    problem = PlanningProblem.from_scenario(scenario)
    uv, _ = problem.camera.project_batch(problem.points_w, *plan(problem).poses(np.array([0.0, 1.0])))
    uv_start, uv_end = uv[0] + [-4.0, 3.0], uv[1] + [3.0, -4.0]  # a few px toward the borders
    model = TrackingModel.from_scenario(scenario)
    p = plan_with_uncertainty(problem, model, uv_start=uv_start, uv_end=uv_end)
    traj = FeatureTrajectory.from_plan(
        p, planned=True, camera=problem.camera, waypoint_period_s=model.servo.waypoint_period_s,
        uv_start=uv_start, uv_end=uv_end,
    )  # fmt: skip
    tb = tracking_bound(traj, model)
    uv_s, _, _ = traj.sample(tb.t)
    inside = (tb.sigma > 0.05) & (tb.sigma < 0.95)  # the ends are the measured images themselves
    cam, s = problem.camera, scenario.constraints
    u = np.minimum(uv_s[..., 0], cam.width - uv_s[..., 0])[inside]
    v = np.minimum(uv_s[..., 1], cam.height - uv_s[..., 1])[inside]
    b = tb.bound[inside]
    tol = 0.05  # the dense check's allowance and the interpolation of the profile
    # each feature keeps the planning margin plus its own tracking bound: s_star's margin minus
    # the worst tracking error is still the planning margin
    assert np.all(u >= s.planning_margin_u_px + b[..., 0] - tol)
    assert np.all(v >= s.planning_margin_v_px + b[..., 1] - tol)
    # without the offsets in the margins the same trajectory would come closer
    plain = plan_with_uncertainty(problem, model)
    loose = FeatureTrajectory.from_plan(
        plain, planned=True, camera=problem.camera, waypoint_period_s=model.servo.waypoint_period_s,
        uv_start=uv_start, uv_end=uv_end,
    )  # fmt: skip
    uv_l, _, _ = loose.sample(tb.t)
    assert cam.margin(uv_l[inside]).min() < cam.margin(uv_s[inside]).min()


def test_the_blocked_filter_is_the_recurrence():
    from vsplan.planning.uncertainty import first_order_filter

    rng = np.random.default_rng(0)
    for K in (1, 63, 64, 65, 1000):
        c, a = rng.random((K, 4, 2)), 0.9905
        b, expected = np.zeros((4, 2)), []
        for k in range(K):
            b = a * b + c[k]
            expected.append(b)
        np.testing.assert_allclose(first_order_filter(a, c), np.array(expected), rtol=1e-12)


def test_the_limits_law_is_slowed_where_the_margins_at_full_speed_have_no_solution(monkeypatch):
    """``random_panda_s1_001`` on the limits time law: at full speed the margins for its stated
    uncertainties have no solution (the tracking bound grows with the features' speed); at half
    the speed limits they have one, and the plan says so (``time_scale``), keeps the margins
    derived from its own slowed trajectory, and is tracked over a longer time."""
    from vsplan.generate import random_scenario
    from vsplan.scenario import scenario_from_dict

    d = random_scenario(1, 1, "panda")
    scenario = scenario_from_dict(d, name=d["name"], source=d["name"])
    assert scenario.servo.timing == "limits"
    slowed = plan_scenario(scenario)
    assert slowed.time_scale == 0.5
    assert slowed.margin_excess_px <= SETTLED_PX
    cam, points = scenario.camera, scenario.target_points_world
    ends = {
        "uv_start": cam.project(points, scenario.T_wc_initial)[0],
        "uv_end": cam.project(points, scenario.T_wc_desired)[0],
    }
    timed = {"planned": True, "camera": cam, "servo": scenario.servo, **ends}
    full = FeatureTrajectory.timed(replace(slowed, time_scale=1.0), **timed)
    half = FeatureTrajectory.timed(slowed, **timed)
    # speeds halved and accelerations quartered: the same path in twice the time
    assert half.duration == pytest.approx(2.0 * full.duration, rel=1e-6)
    monkeypatch.setattr("vsplan.planning.uncertainty.SLOWER_SCALES", (1.0,))
    with pytest.raises(InfeasibleError, match="for the stated uncertainties"):
        plan_scenario(scenario)


def test_the_plan_counts_its_rounds_and_times_their_stages(monkeypatch):
    import vsplan.planning.uncertainty as uncertainty

    calls = []
    planner = uncertainty.plan
    monkeypatch.setattr(uncertainty, "plan", lambda problem: calls.append(problem) or planner(problem))
    p = uncertainty.plan_scenario(load_scenario("paper"))
    assert p.plans == len(calls) >= 2  # the first plan, then at least one round with margins
    assert set(p.stage_ms) == {"plans", "bounds"} and min(p.stage_ms.values()) > 0.0
    assert sum(p.stage_ms.values()) <= p.plan_time_ms  # the stages are parts of the whole
    stated = uncertainty.plan_scenario(load_scenario("paper", {"constraints.planning_margin_px": 30.0}))
    assert stated.plans == 1 and stated.stage_ms == {}  # a stated margin: one plan, no rounds
