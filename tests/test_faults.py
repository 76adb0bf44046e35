"""Faults of the loop, one by one: each is applied, and reproducible."""

import itertools

import numpy as np
import pytest

from vsplan.errors import InputError
from vsplan.scenario import FaultSettings, load_scenario
from vsplan_sim.actuation import Actuator
from vsplan_sim.detect import Detection
from vsplan_sim.episode import controller_camera, convergence_threshold_px, run_episode, summary
from vsplan_sim.sensors import FaultySensor


class _Fixed:
    name, marker_radius, image = "fixed", 0.0, None

    def measure(self, timings):
        return Detection(np.array([[10.0, 20.0], [30.0, 40.0]]), np.zeros(2), (None, None))


def test_pixel_noise_has_the_requested_sigma_and_is_seeded():
    a, b = FaultySensor(_Fixed(), 0.7, 0.0, seed=5), FaultySensor(_Fixed(), 0.7, 0.0, seed=5)
    samples = np.array([a.measure({}).uv for _ in range(4000)])
    assert samples.std(axis=0).mean() == pytest.approx(0.7, rel=0.05)
    assert samples.mean(axis=0) == pytest.approx(np.array([[10.0, 20.0], [30.0, 40.0]]), abs=0.05)
    np.testing.assert_array_equal(b.measure({}).uv, samples[0])


def test_lost_frames_have_the_requested_rate():
    sensor = FaultySensor(_Fixed(), 0.0, 0.3, seed=1)
    lost = [sensor.measure({}).missing == ("frame lost", "frame lost") for _ in range(5000)]
    assert np.mean(lost) == pytest.approx(0.3, abs=0.02)


def test_actuation_delay_and_noise():
    delayed = Actuator(FaultSettings(actuation_delay_steps=2))
    commands = [np.full(6, k + 1.0) for k in range(4)]
    sent = [delayed.apply(c)[0] for c in commands]
    np.testing.assert_array_equal(sent[0], 0.0)
    np.testing.assert_array_equal(sent[1], 0.0)
    np.testing.assert_array_equal(sent[2], commands[0])
    noisy = Actuator(FaultSettings(actuation_noise_linear=0.01, actuation_noise_angular=0.0))
    applied = np.array([noisy.apply(np.ones(6))[1] for _ in range(4000)])
    assert applied[:, :3].std() == pytest.approx(0.01, rel=0.05)
    np.testing.assert_array_equal(applied[:, 3:], 1.0)


def test_calibration_error_scales_the_controllers_intrinsics():
    s = load_scenario("paper", {"faults.calibration_error": 0.05})
    cam = controller_camera(s)
    assert (cam.fx, cam.fy, cam.cx, cam.cy) == pytest.approx((1050.0, 1050.0, 268.8, 268.8))
    plain = load_scenario("paper")
    assert controller_camera(plain) == plain.camera
    assert FaultSettings(calibration_error=0.05).calibration_error == (0.05, 0.05, 0.05, 0.05)
    each = controller_camera(load_scenario("paper", {"faults.calibration_error": [0.05, -0.05, 0.03, -0.02]}))
    assert (each.fx, each.fy, each.cx, each.cy) == pytest.approx((1050.0, 950.0, 263.68, 250.88))


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ([0.05, -0.05, 0.05], "faults.calibration_error = [0.05, -0.05, 0.05]: expected a fraction"),
        ([0.05, -0.05, 0.6, 0.0], "faults.calibration_error[2] = 0.6: expected a fraction in (-0.5, 0.5)"),
        ("x", "calibration_error = 'x': expected a fraction in (-0.5, 0.5), e.g. 0.05, or a list of 4"),
    ],
)
def test_a_calibration_error_is_one_fraction_or_four(value, message):
    with pytest.raises(InputError) as e:
        load_scenario("paper", {"faults.calibration_error": value})
    assert message in str(e.value)


@pytest.mark.parametrize(
    "override",
    [
        {"faults.calibration_error": 0.05},
        {"faults.calibration_error": -0.05},
        {"faults.actuation_delay_steps": 1},
        {"sensor.noise_px": 0.5},
        # a 10 % depth error biases the tracking by about 2.7 px toward the border on paper: the
        # margins derived from the default uncertainties (vsplan.planning.uncertainty) keep it
        {"faults.depth_error": 0.1},
        {"faults.depth_error": -0.1},
    ],
    ids=["calibration+5%", "calibration-5%", "delay", "noise", "depth+10%", "depth-10%"],
)
def test_planned_paper_under_one_fault_keeps_the_margin(override):
    base = summary(run_episode(load_scenario("paper", {"sensor.type": "projection"}), "planned"))
    faulty = summary(
        run_episode(load_scenario("paper", {"sensor.type": "projection", **override}), "planned")
    )
    assert faulty["status"] == "converged"
    assert faulty["min_margin_px"]["true"] >= 20.0  # the promise, under the fault
    # the fault changed the episode
    assert (faulty["steps"], round(faulty["path_length_m"], 6)) != (
        base["steps"],
        round(base["path_length_m"], 6),
    )


def test_convergence_threshold_is_three_sigmas_of_the_window_mean():
    s = load_scenario("paper", {"sensor.noise_px": 2.0})
    n = s.servo.convergence_window
    assert convergence_threshold_px(s) == pytest.approx(s.servo.convergence_px + 3.0 * 2.0 / np.sqrt(n))
    assert convergence_threshold_px(load_scenario("paper")) == s.servo.convergence_px
    # Monte Carlo of the test itself: 4 features, noise 2 px, windows of n frames
    rng = np.random.default_rng(0)
    threshold = convergence_threshold_px(s)
    for offset, expected in ((0.0, (0.97, 1.0)), (1.0, (0.2, 0.7)), (2.0, (0.0, 0.001))):
        means = (offset + rng.normal(scale=2.0, size=(20000, n, 4, 2))).mean(axis=1)
        means[..., 1] -= offset  # off by `offset` px along u only
        passed = np.mean(np.linalg.norm(means, axis=-1).max(axis=-1) <= threshold)
        assert expected[0] <= passed <= expected[1], (offset, passed)


def test_under_noise_the_episode_ends_where_the_statistics_say():
    sigma = 2.0
    s = load_scenario("paper", {"sensor.type": "projection", "sensor.noise_px": sigma, "sensor.seed": 1})
    result = run_episode(s, "planned")
    assert result.status == "converged"
    n, m = s.servo.convergence_window, s.sensor.teaching_frames
    # true final features vs the true desired image: the threshold, plus 3 sigma (2-D) of the
    # noise left in the window's mean and in the taught desired image
    bound = convergence_threshold_px(s) + 3.0 * np.sqrt(2.0) * sigma * (1 / np.sqrt(n) + 1 / np.sqrt(m))
    uv_goal, _ = s.camera.project(s.target_points_world, s.T_wc_desired)
    true_error = np.linalg.norm(np.mean([r.uv_true for r in result.steps[-n:]], axis=0) - uv_goal, axis=1)
    assert true_error.max() <= bound
    assert bound < 2.0 * sigma + 1.0  # tighter than the old max(convergence_px, 2 sigma) test allowed


def test_planned_paper_keeps_the_margin_at_every_sign_corner_of_the_calibration_error():
    """fx, fy, cx, cy each 5 % off, at the 16 sign corners (aspect-ratio errors among them), with
    the depths 10 % too small: the margins derived from the stated uncertainties (5 % on each,
    10 %) keep every true feature 20 px inside, and the episode converges."""
    worst = np.inf
    for signs in itertools.product((-0.05, 0.05), repeat=4):
        override = {
            "faults.calibration_error": list(signs),
            "faults.depth_error": -0.1,
            "sensor.type": "projection",
        }
        f = summary(run_episode(load_scenario("paper", override), "planned"))
        assert f["status"] == "converged", (signs, f["message"])
        worst = min(worst, f["min_margin_px"]["true"])
    assert worst >= 20.0


def test_at_rest_the_damped_feedback_gives_way_to_the_classic_law():
    """``random_varied_s0_013`` (a planar target) under an aspect-ratio calibration error (fx
    -5 %, fy +5 %, cx -5 %, cy +5 %), depths 10 % too small and 1 px of noise: damped at the
    goal too, the error stayed near 2 px, the camera 0.49 m from its goal, until the step
    budget ran out; with the trajectory's end the feedback is the classic law, and it converges."""
    from vsplan.generate import random_scenario
    from vsplan.scenario import scenario_from_dict

    d = random_scenario(0, 13, "varied")
    d["faults"] = {"calibration_error": [-0.05, 0.05, -0.05, 0.05], "depth_error": -0.1}
    d["sensor"] = d.get("sensor", {}) | {"noise_px": 1.0, "type": "projection"}
    f = summary(run_episode(scenario_from_dict(d, name=d["name"], source=d["name"]), "planned"))
    assert f["status"] == "converged", f["message"]
    assert f["final_position_error_m"] < 0.1 and f["min_margin_px"]["true"] >= 20.0


@pytest.mark.parametrize(
    "key", ["calibration_error", "depth_error", "actuation_noise_linear", "push_at_s", "seed"]
)
def test_a_fault_key_in_servo_says_where_it_moved(key):
    with pytest.raises(InputError) as e:
        load_scenario("paper", {f"servo.{key}": 0.05 if key != "seed" else 3})
    assert str(e.value).startswith(f"builtin:paper: servo.{key} = ")
    assert f"expected no {key} in [servo]: it moved to [faults] (write faults.{key})" in str(e.value)


def test_the_faults_table_reaches_the_loop():
    faults = {"calibration_error": [0.05, 0.0, 0.0, -0.02], "depth_error": 0.1, "actuation_delay_steps": 2}
    s = load_scenario("paper", {f"faults.{k}": v for k, v in faults.items()} | {"faults.seed": 7})
    assert s.faults.calibration_error == (0.05, 0.0, 0.0, -0.02) and s.faults.depth_error == 0.1
    assert (s.faults.actuation_delay_steps, s.faults.seed) == (2, 7)
    cam = controller_camera(s)
    assert cam.fx == pytest.approx(s.camera.fx * 1.05, rel=1e-12)  # (1 + 0.05) rounds once
    assert cam.cy == pytest.approx(s.camera.cy * 0.98, rel=1e-12) and (cam.fy, cam.cx) == (
        s.camera.fy,
        s.camera.cx,
    )
    assert load_scenario("paper").faults == FaultSettings()  # all off by default
