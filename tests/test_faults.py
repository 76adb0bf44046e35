"""Faults of the loop, one by one: each is applied, and reproducible."""

import numpy as np
import pytest

from sim.actuation import Actuator
from sim.detect import Detection
from sim.episode import controller_camera, run_episode, summary
from sim.sensors import FaultySensor
from vsplan.scenario import ServoSettings, load_scenario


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
    delayed = Actuator(ServoSettings(actuation_delay_steps=2))
    commands = [np.full(6, k + 1.0) for k in range(4)]
    sent = [delayed.apply(c)[0] for c in commands]
    np.testing.assert_array_equal(sent[0], 0.0)
    np.testing.assert_array_equal(sent[1], 0.0)
    np.testing.assert_array_equal(sent[2], commands[0])
    noisy = Actuator(ServoSettings(actuation_noise_linear=0.01, actuation_noise_angular=0.0))
    applied = np.array([noisy.apply(np.ones(6))[1] for _ in range(4000)])
    assert applied[:, :3].std() == pytest.approx(0.01, rel=0.05)
    np.testing.assert_array_equal(applied[:, 3:], 1.0)


def test_calibration_error_scales_the_controllers_intrinsics():
    s = load_scenario("paper", {"servo.calibration_error": 0.05})
    cam = controller_camera(s)
    assert (cam.fx, cam.fy, cam.cx, cam.cy) == pytest.approx((1050.0, 1050.0, 268.8, 268.8))
    plain = load_scenario("paper")
    assert controller_camera(plain) == plain.camera


@pytest.mark.parametrize(
    "override",
    [
        {"servo.calibration_error": 0.05},
        {"servo.depth_error": 0.1},
        {"servo.actuation_delay_steps": 1},
        {"sensor.noise_px": 0.5},
    ],
)
def test_planned_paper_under_one_fault(override):
    base = summary(run_episode(load_scenario("paper", {"sensor.type": "projection"}), "planned"))
    faulty = summary(
        run_episode(load_scenario("paper", {"sensor.type": "projection", **override}), "planned")
    )
    assert faulty["status"] == "converged"
    assert faulty["min_margin_px"]["true"] > 18.0
    # the fault changed the episode
    assert (faulty["steps"], round(faulty["path_length_m"], 6)) != (
        base["steps"],
        round(base["path_length_m"], 6),
    )
