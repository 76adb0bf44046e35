"""End-to-end closed-loop episodes: rendered, detected, servoed in MuJoCo."""

import json

import numpy as np
import pytest

from vsplan.errors import SensingError
from vsplan.planning.uncertainty import plan_scenario
from vsplan.rotations import rotation_angle
from vsplan.scenario import load_scenario
from vsplan_sim.episode import run_episode, summary
from vsplan_sim.record import record_episode
from vsplan_sim.render import SceneRenderer
from vsplan_sim.sensors import RenderSensor


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("paper")


@pytest.fixture(scope="module")
def planned(scenario, tmp_path_factory):
    log = tmp_path_factory.mktemp("run") / "log.json"
    result = record_episode(scenario, "planned", log=log)
    return result, json.loads(log.read_text())


def test_planned_converges_and_keeps_every_feature_inside(planned, scenario):
    result, _ = planned
    s = summary(result)
    assert s["status"] == "converged" and s["converged"]
    assert s["final_feature_error_px"] <= 0.5
    assert s["final_position_error_m"] < 0.01 and s["final_rotation_error_rad"] < 0.01
    detected = np.array([r.uv_detected for r in result.steps])
    true = np.array([r.uv_true for r in result.steps])
    assert np.isfinite(detected).all()
    cam = scenario.camera
    assert cam.margin(detected).min() >= 20.0
    assert cam.margin(true).min() >= 20.0
    assert s["min_margin_px"]["detected"] == pytest.approx(cam.margin(detected).min())
    # the camera really moved along a detour: longer than the straight line, but not by much
    assert 1.0 < s["path_length_m"] / s["straight_line_length_m"] < 1.1
    # the trajectory was tracked: features within 2 px of the desired ones all along
    desired = np.array([r.uv_desired for r in result.steps])
    assert np.linalg.norm(detected - desired, axis=-1).max() < 2.0


def test_detected_features_agree_with_the_ground_truth(planned):
    result, _ = planned
    detected = np.array([r.uv_detected for r in result.steps])
    true = np.array([r.uv_true for r in result.steps])
    error = np.linalg.norm(detected - true, axis=-1)
    assert error.mean() < 0.1 and error.max() < 0.3


def test_log_has_summary_scene_and_steps(planned, scenario):
    result, log = planned
    assert log["status"] == "converged" and log["complete"] is True
    assert log["camera"]["fx"] == 1000.0 and len(log["target_points_world"]) == 4 and log["margin_px"] == 20.0
    assert len(log["steps"]) == len(result.steps)
    step = log["steps"][10]
    assert set(step) == {"t", "camera", "uv_detected", "uv_true", "uv_desired", "velocity", "bridged"}
    assert log["bridged_frames"] == 0 and step["bridged"] == [False] * 4
    assert step["t"] == pytest.approx(10 * scenario.servo.dt)
    assert len(step["camera"]["position"]) == 3 and len(step["camera"]["rotvec"]) == 3
    assert len(step["uv_detected"]) == 4 and len(step["velocity"]) == 6
    first = log["steps"][0]["camera"]["position"]
    np.testing.assert_allclose(first, scenario.T_wc_initial.t, atol=1e-9)


def test_straight_path_loses_a_feature_in_closed_loop(scenario):
    s = summary(run_episode(scenario, "straight"))
    assert s["min_margin_px"]["true"] < 20.0
    assert s["min_margin_px"]["detected"] < 20.0
    assert s["status"] == "feature_lost"


def test_classic_ibvs_converges_on_paper(scenario):
    s = summary(run_episode(scenario, "ibvs"))
    assert s["status"] == "converged" and s["final_feature_error_px"] <= 0.5


def test_features_come_from_the_image(scenario, monkeypatch):
    """Paint over one marker in the rendered image after 50 steps: the loop must lose it (after
    bridging it for ``max_lost_frames`` frames)."""
    read, alone = SceneRenderer.read, SceneRenderer.eye_windows
    count = {"n": 0}  # frames measured: the teaching images, then one per step

    def counted(measure):
        def wrapped(self, timings):
            count["n"] += 1
            return measure(self, timings)

        return wrapped

    def painted(image):
        image = image.copy()
        red = (image[..., 0] > 120) & (image[..., 1] < 40) & (image[..., 2] < 40)
        image[red] = 160
        return image

    def later(pixels):
        return count["n"] > 2 * scenario.sensor.teaching_frames + 50  # the teaching images, then 50 steps

    def read_painted(self, windows=None):  # the windows the tracker reads, or the whole image
        pixels = read(self, windows)
        if not later(pixels):
            return pixels
        return painted(pixels) if windows is None else [painted(p) for p in pixels]

    def alone_painted(self, data, windows):  # the windows drawn alone
        got = alone(self, data, windows)
        if got is None or not later(got):
            return got
        crops, drawing, reading = got
        return [painted(c) for c in crops], drawing, reading

    monkeypatch.setattr(RenderSensor, "measure", counted(RenderSensor.measure))
    monkeypatch.setattr(SceneRenderer, "read", read_painted)
    monkeypatch.setattr(SceneRenderer, "eye_windows", alone_painted)
    result = run_episode(scenario, "planned")
    frames = scenario.sensor.max_lost_frames
    assert result.status == "feature_lost"
    assert len(result.steps) == 50 + frames + 1
    assert f"target point 0 not found for {frames + 1} frames at step {50 + frames}" in result.message
    bridged = np.array([r.bridged for r in result.steps])
    assert bridged[:50].sum() == 0 and bridged[50:, 0].all() and not bridged[:, 1:].any()
    assert np.isnan(result.steps[-1].uv_detected[0]).all()
    assert np.all(result.steps[-1].velocity == 0.0)  # the camera is stopped


def test_plan_from_estimated_poses_matches_plan_from_true_poses(planned, scenario):
    result, _ = planned
    estimated = result.plan
    true = plan_scenario(scenario)  # the same margins for the uncertainties, from the projections
    # the estimated end poses are within a few mm of the true ones
    for a, b in ((estimated.waypoints[0], true.waypoints[0]), (estimated.waypoints[-1], true.waypoints[-1])):
        assert np.linalg.norm(a.planned.t - b.planned.t) < 5e-3
    sigma = np.linspace(0.0, 1.0, 501)
    _, t_est = estimated.poses(sigma)
    _, t_true = true.poses(sigma)
    assert np.linalg.norm(t_est - t_true, axis=1).max() < 1e-2
    assert abs(len(estimated.waypoints) - len(true.waypoints)) <= 2
    assert abs(sum(w.corrected for w in estimated.waypoints) - sum(w.corrected for w in true.waypoints)) <= 5


def test_pose_estimation_failure_is_bridged_then_ends_the_episode_with_sensing_failed(monkeypatch, tmp_path):
    import vsplan_sim.tracking

    original, calls = vsplan_sim.tracking.estimate_pose, {"n": 0}

    def flaky(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] in (20, 21) or calls["n"] > 60:  # two short failures, then for good
            raise SensingError("solvePnP found no pose for the detected markers")
        return original(*args, **kwargs)

    monkeypatch.setattr(vsplan_sim.tracking, "estimate_pose", flaky)
    scenario = load_scenario("paper", {"sensor.type": "projection"})
    log = tmp_path / "log.json"
    result = record_episode(scenario, "planned", log=log)
    frames = scenario.sensor.max_lost_frames
    assert result.status == "sensing_failed"
    assert len(result.steps) == 60 + frames + 1  # the loop's first frame is call 1
    bridged = np.array([r.bridged.all() for r in result.steps])
    assert list(np.flatnonzero(bridged[:60])) == [19, 20]  # the short failures were bridged
    assert bridged[60:].all() and np.all(result.steps[-1].velocity == 0.0)
    assert f"pose estimation failed for {frames + 1} frames (solvePnP found no pose" in result.message
    data = json.loads(log.read_text())
    assert data["status"] == "sensing_failed" and len(data["steps"]) == len(result.steps)


def test_a_failed_teaching_ends_the_episode_with_zero_steps_and_a_log(monkeypatch, tmp_path):
    import vsplan_sim.episode

    def no_pose(*args, **kwargs):
        raise SensingError("pose estimate puts a target point behind the camera")

    monkeypatch.setattr(vsplan_sim.episode, "estimate_pose", no_pose)
    log = tmp_path / "log.json"
    result = record_episode(load_scenario("paper", {"sensor.type": "projection"}), "planned", log=log)
    assert result.status == "sensing_failed" and result.steps == ()
    assert result.message == "desired image: pose estimate puts a target point behind the camera"
    s = summary(result)
    assert s["steps"] == 0 and s["final_position_error_m"] is None and s["min_margin_px"]["true"] is None
    data = json.loads(log.read_text())
    assert data["status"] == "sensing_failed" and data["steps"] == [] and data["complete"] is True


def test_a_marker_too_small_to_detect_is_said_to_be_so():
    """`paper` from 15 m: each rendered marker covers about 2.8 px, under the detector's 4 px; the
    message says so and how to fix it, with the area of the small-sphere approximation pi (f r / Z)^2."""
    scenario = load_scenario("paper", {"initial.position": [0.0, -15.0, 0.0]})
    result = run_episode(scenario, "planned")
    assert result.status == "sensing_failed" and result.steps == ()
    head, area = result.message.split(" covers about ")
    assert head.startswith(
        "initial image: target point 0 not found: its marker (radius 0.0141 m, 15.00 m away)"
    )
    r = scenario.marker_radius_m
    assert float(area.split(" px")[0]) == pytest.approx(np.pi * (1000.0 * r / 15.0) ** 2, abs=0.06)
    assert area.endswith("raise [sensor] marker_radius_m or bring the camera closer")


def test_only_a_small_marker_in_view_is_called_small():
    from types import SimpleNamespace

    from vsplan.poses import Pose
    from vsplan_sim.episode import _too_small
    from vsplan_sim.scene import build_scene

    scenario = load_scenario("paper")
    scene = build_scene(scenario)
    eye = SimpleNamespace(marker_radius=scene.marker_radius)
    R = scenario.T_wc_initial.R
    assert "covers about" in _too_small(scene, eye, Pose(R, np.array([0.0, -15.0, 0.0])), 0)
    assert _too_small(scene, eye, Pose(R, np.array([0.0, -1.5, 0.0])), 0) == ""  # big enough
    assert _too_small(scene, eye, Pose(R, np.array([40.0, -15.0, 0.0])), 0) == ""  # out of view
    assert (
        _too_small(scene, SimpleNamespace(marker_radius=0.0), Pose(R, np.array([0.0, -15.0, 0.0])), 0) == ""
    )


def test_the_clock_is_mujocos_and_advances_by_dt(planned, scenario):
    result, _ = planned
    t = np.array([r.t for r in result.steps])
    assert t[0] == 0.0
    np.testing.assert_allclose(np.diff(t), scenario.servo.dt, rtol=1e-9)


def _true_margins(path):
    """Status and the least true margin [px] at every step of ``planned`` on a scenario file."""
    result = run_episode(load_scenario(path), "planned", sensor="render")
    cam = result.scenario.camera
    return result.status, np.array([cam.margin(r.uv_true).min() for r in result.steps])


def test_planned_keeps_the_true_margin_at_every_step_on_random_scenarios(tmp_path):
    """Six random scenarios (two of each hard category), rendered and detected: every step's
    true features stay 20 px inside, and every episode converges."""
    import multiprocessing

    from vsplan.generate import write_random_scenarios

    paths = write_random_scenarios(6, 1, tmp_path)
    with multiprocessing.get_context("spawn").Pool(2) as pool:
        outcomes = pool.map(_true_margins, [str(p) for p in paths])
    for path, (status, margins) in zip(paths, outcomes, strict=True):
        assert status == "converged", path.name
        assert len(margins) > 100 and margins.min() >= 20.0, (path.name, margins.min())


def test_on_a_rail_the_turned_plan_is_tracked_and_ibvs_leaves_the_rail():
    """``rail_turn``: the camera's centre may leave the straight chord by 1 cm. The plan turns
    the camera (``[planner] rotation = "adapt"``) and the loop tracks that rotation: every true
    feature 20 px inside and the centre within 5 mm of the box (the tracking error); IBVS also
    converges, by a detour that leaves the rail by tens of centimetres. The turned plan's centre
    slides along the rail where its feasible stretch moves (0.76 m/s at the quintic's peak):
    the time law slows it to the speed limit there, so no control period saturates (89 did
    with the quintic alone)."""
    scenario = load_scenario("rail_turn")
    result = run_episode(scenario, "planned")
    s = summary(result)
    assert s["status"] == "converged"
    assert s["min_margin_px"]["true"] >= 20.0
    assert s["workspace_excess_m"] < 0.005
    assert s["saturated_steps"] == 0
    p = result.plan
    assert p is not None and p.problem.adapted_rotation is not None
    # the camera's rotation followed the turned plan, not the geodesic: where the camera passed
    # the waypoint of the largest turn, it is closer to the planned rotation than to the geodesic's
    i = int(np.argmax(summary_turns(p)))
    k = int(np.argmin([np.linalg.norm(r.T_wc.t - p.planned_positions[i]) for r in result.steps]))
    R_cam = result.steps[k].T_wc.R
    assert rotation_angle(R_cam.T @ p.rotations[i]) < 0.5 * rotation_angle(R_cam.T @ p.straight_rotations[i])
    ibvs = summary(run_episode(scenario, "ibvs"))
    assert ibvs["status"] == "converged" and ibvs["workspace_excess_m"] > 0.1


def summary_turns(p):
    """The angle [rad] between each planned waypoint's rotation and the geodesic's."""
    R = np.swapaxes(p.straight_rotations, -1, -2) @ p.rotations
    return np.arccos(np.clip((np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0))


def test_feedback_damping_removes_the_noise_jitter_where_the_image_barely_sees_a_direction(tmp_path):
    """``random_s1_006`` with 1 px of pixel noise: its interaction matrix has weak directions,
    into which the pseudo-inverse (``[servo] feedback_damping = 0``) turns the noise: the camera
    path more than 1.25 times the straight line (1.34 measured; 1.5 with the paper's time law,
    whose trajectory is longer). With the default (0.1 per px of stated noise)
    the same episode converges with the path within 1.1 times the straight line and every true
    feature still 20 px inside."""
    from dataclasses import replace

    from vsplan.controllers.ibvs import tracking_damping
    from vsplan.generate import write_random_scenarios

    path = write_random_scenarios(7, 1, tmp_path)[6]
    results = {}
    for mu in (0.0, None):
        scenario = load_scenario(str(path), {"sensor.noise_px": 1.0})
        scenario = replace(scenario, servo=replace(scenario.servo, feedback_damping=mu))
        assert tracking_damping(scenario.servo, scenario.sensor.noise_px) == (0.0 if mu == 0.0 else 0.1)
        result = run_episode(scenario, "planned")
        positions = np.array([r.T_wc.t for r in result.steps])
        length = np.linalg.norm(np.diff(positions, axis=0), axis=1).sum()
        margin = min(scenario.camera.margin(r.uv_true).min() for r in result.steps)
        results[mu] = result.status, length / np.linalg.norm(positions[-1] - positions[0]), margin
    assert results[0.0][1] > 1.25, results
    status, ratio, margin = results[None]
    assert status == "converged" and ratio < 1.1 and margin >= 20.0, results


def test_saturated_steps_counts_the_periods_the_speed_limits_scaled_down():
    """The summary's ``saturated_steps`` against the log: without actuation faults the twist
    applied is the one sent, and a scaled-down twist sits on one of its limits (IBVS from the
    initial image: 459 of its 572 steps here, until the error has shrunk; a planned trajectory
    is timed within the limits, none in its first 50 steps)."""
    s = load_scenario("paper", {"sensor.type": "projection"})
    result = run_episode(s, "ibvs")
    v = np.array([r.velocity for r in result.steps])
    lin, ang = np.linalg.norm(v[:, :3], axis=1), np.linalg.norm(v[:, 3:], axis=1)
    on_a_limit = (lin >= s.servo.max_linear_speed * (1 - 1e-12)) | (
        ang >= s.servo.max_angular_speed * (1 - 1e-12)
    )
    assert 50 < summary(result)["saturated_steps"] == int(on_a_limit.sum()) < len(result.steps) - 50
    calm = load_scenario("paper", {"sensor.type": "projection", "servo.max_steps": 50})
    assert summary(run_episode(calm, "planned"))["saturated_steps"] == 0
