"""The feature observer: noise reduced as an alpha filter, no lag with a right model, a bounded
lag with a wrong one, and jumps taken at once."""

import math

import numpy as np
import pytest

from vsplan.camera import Camera
from vsplan.servo import FeatureObserver, image_velocity

CAM = Camera(640, 480, 600.0, 560.0, 330.0, 235.0, 1.5)
UV = np.array([[200.0, 150.0], [420.0, 160.0], [410.0, 330.0], [210.0, 320.0]])
Z = np.array([1.2, 1.3, 1.25, 1.1])
DT = 0.01


def test_gain_one_passes_the_detections_through():
    obs = FeatureObserver(CAM, 1.0, reset_px=5.0)
    rng = np.random.default_rng(0)
    for _ in range(5):
        uv = UV + rng.normal(size=UV.shape)
        np.testing.assert_array_equal(obs.update(uv, Z, rng.normal(size=6), DT), uv)


@pytest.mark.parametrize("K", [0.05, 0.1, 0.3])
def test_noise_reaches_the_controller_as_an_alpha_filter_passes_it(K):
    obs = FeatureObserver(CAM, K, reset_px=1e9)
    rng = np.random.default_rng(1)
    out = np.array([obs.update(UV + rng.normal(size=UV.shape), Z, np.zeros(6), DT) for _ in range(20000)])
    std = (out[200:] - UV).std()
    assert std == pytest.approx(math.sqrt(K / (2.0 - K)), rel=0.05)  # 1 px of noise in


def test_with_the_right_model_the_moving_features_are_followed_without_lag():
    v = np.array([0.05, -0.02, 0.03, 0.1, -0.05, 0.08])
    obs = FeatureObserver(CAM, 0.1, reset_px=5.0)
    uv, worst = UV.copy(), 0.0
    for _ in range(200):  # the true motion is the model's, integrated at a finer step
        for _ in range(10):
            uv = uv + image_velocity(CAM, uv[None], Z[None], v[None])[0] * DT / 10
        worst = max(worst, float(np.abs(obs.update(uv, Z, v, DT) - uv).max()))
    assert worst < 0.05  # px: only the model's first-order step


def test_with_a_wrong_model_the_lag_stays_within_its_bound():
    K, v = 0.1, np.array([0.1, 0.0, 0.05, 0.0, 0.2, 0.0])
    real = Camera(640, 480, 630.0, 588.0, 346.5, 246.75, 1.5)  # 5 % off
    obs = FeatureObserver(CAM, K, reset_px=1e9)
    uv = UV.copy()
    eps_bound, lag = 0.0, []
    for _ in range(300):
        f = np.abs(
            image_velocity(real, uv[None], Z[None], v[None])[0]
            - image_velocity(CAM, uv[None], Z[None], v[None])[0]
        )
        eps_bound = (1.0 - K) * (eps_bound + f.max() * DT)  # vsplan.planning.uncertainty's recurrence
        uv = uv + image_velocity(real, uv[None], Z[None], v[None])[0] * DT
        lag.append((np.abs(obs.update(uv, Z, v, DT) - uv).max(), eps_bound))
    lag = np.array(lag)
    assert np.all(lag[:, 0] <= lag[:, 1] * 1.05 + 1e-9)  # a first-order bound: the model is taken at s_hat
    assert lag[-1, 0] > 0.5 * lag[-1, 1]  # and it is not loose


def test_a_jump_restarts_the_estimate():
    obs = FeatureObserver(CAM, 0.1, reset_px=5.0)
    obs.update(UV, Z, np.zeros(6), DT)
    moved = UV + np.array([40.0, 0.0])
    np.testing.assert_array_equal(obs.update(moved, Z, np.zeros(6), DT), moved)
    small = moved + 1.0
    np.testing.assert_allclose(obs.update(small, Z, np.zeros(6), DT), moved + 0.1)


def test_the_loop_gives_the_trackers_an_observer_whose_jumps_are_above_the_noise():
    from vsplan.scenario import load_scenario
    from vsplan_sim.loop import OBSERVER_RESET_PX, feature_observer

    for sigma in (0.0, 1.0, 2.0):
        scenario = load_scenario("paper", {"sensor.noise_px": sigma})
        for controller in ("planned", "straight"):
            obs = feature_observer(scenario, controller, scenario.camera)
            assert obs.K == scenario.servo.feature_filter_gain == 0.1
            assert obs.reset_px == OBSERVER_RESET_PX + 5.0 * sigma
        assert feature_observer(scenario, "ibvs", scenario.camera) is None
        assert feature_observer(scenario, "pbvs", scenario.camera) is None
    # at 2 px of noise the innovations (about 2.2 px per coordinate) never look like a jump
    obs = feature_observer(load_scenario("paper", {"sensor.noise_px": 2.0}), "planned", CAM)
    rng = np.random.default_rng(2)
    obs.update(UV, Z, np.zeros(6), DT)
    for _ in range(2000):
        out = obs.update(UV + rng.normal(scale=2.0, size=UV.shape), Z, np.zeros(6), DT)
        assert np.abs(out - UV).max() < 4.0  # filtered (0.23 x 2 px), never reset to a raw detection
