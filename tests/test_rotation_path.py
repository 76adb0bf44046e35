"""The rotation through key rotations (vsplan.rotation_path) against the geodesic and closed forms."""

import numpy as np
import pytest

from vsplan.planning.straight import StraightPath
from vsplan.poses import Pose
from vsplan.rotation_path import KeyedRotation
from vsplan.rotations import exp_so3, rotation_angle


def _random_rotation(rng) -> np.ndarray:
    w = rng.normal(size=3)
    return exp_so3(w / np.linalg.norm(w) * rng.uniform(0.1, 3.0))


def test_two_keys_are_the_straight_geodesic():
    rng = np.random.default_rng(3)
    T0, T1 = Pose(_random_rotation(rng), rng.normal(size=3)), Pose(_random_rotation(rng), rng.normal(size=3))
    straight = StraightPath(T0, T1)
    keyed = KeyedRotation(np.array([0.0, 1.0]), np.stack([T0.R, T1.R]))
    s = rng.uniform(0.0, 1.0, 50)
    assert np.abs(keyed.rotation(s) - straight.rotation(s)).max() < 1e-12
    t, M = rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    assert np.abs(keyed.camera_points(s, t, M) - straight.camera_points(s, t, M)).max() < 1e-12
    assert np.allclose(keyed.angle(s[:25], s[25:]), straight.angle(s[:25], s[25:]), atol=1e-12)
    assert np.allclose(keyed.rate(s), straight.rate(s), atol=1e-12)


def test_keys_are_met_and_each_segment_is_a_geodesic():
    rng = np.random.default_rng(4)
    sig = np.array([0.0, 0.2, 0.35, 0.8, 1.0])
    R = np.stack([_random_rotation(rng) for _ in sig])
    keyed = KeyedRotation(sig, R)
    assert np.abs(keyed.rotation(sig) - R).max() < 1e-12
    for k in range(len(sig) - 1):
        a, b = sig[k], sig[k + 1]
        phi = rotation_angle(R[k].T @ R[k + 1])
        for lam in (0.1, 0.5, 0.9):  # the angle from the first key grows linearly: a geodesic
            R_s = keyed.rotation(a + lam * (b - a))
            assert rotation_angle(R[k].T @ R_s) == pytest.approx(lam * phi, abs=1e-9)
            assert rotation_angle(R_s.T @ R[k + 1]) == pytest.approx((1.0 - lam) * phi, abs=1e-9)
        assert keyed.angle(a, b) == pytest.approx(phi, abs=1e-12)
        mid = 0.5 * (a + b)  # the rate: a finite difference of the turned angle
        h = 1e-6
        fd = rotation_angle(keyed.rotation(mid - h).T @ keyed.rotation(mid + h)) / (2 * h)
        assert keyed.rate(mid) == pytest.approx(fd, rel=1e-5)
    s = np.linspace(0.0, 1.0, 2001)  # continuous: neighbouring samples close
    Rs = keyed.rotation(s)
    steps = [rotation_angle(Rs[i].T @ Rs[i + 1]) for i in range(len(s) - 1)]
    assert max(steps) < keyed.rate(s).max() * (s[1] - s[0]) + 1e-9


def test_camera_points_are_the_rotation_transposed():
    rng = np.random.default_rng(5)
    sig = np.array([0.0, 0.5, 1.0])
    keyed = KeyedRotation(sig, np.stack([_random_rotation(rng) for _ in sig]))
    s, t, M = rng.uniform(0, 1, 20), rng.normal(size=(20, 3)), rng.normal(size=(20, 3))
    expected = np.einsum("pji,pj->pi", keyed.rotation(s), M - t)
    assert np.abs(keyed.camera_points(s, t, M) - expected).max() < 1e-12


@pytest.mark.parametrize("sig", [[0.0, 0.5], [0.1, 1.0], [0.0, 0.5, 0.5, 1.0]])
def test_keys_must_increase_from_zero_to_one(sig):
    with pytest.raises(ValueError, match="key progresses"):
        KeyedRotation(np.array(sig), np.stack([np.eye(3)] * len(sig)))
