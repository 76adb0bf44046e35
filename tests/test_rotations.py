import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from reference import random_rotation, rotation_about

from vsplan.rotations import (
    exp_so3,
    from_quat_wxyz,
    from_rpy,
    geodesic,
    log_so3,
    look_at,
    rotation_angle,
    skew,
    to_quat_wxyz,
    vee,
)

unit = st.tuples(*[st.floats(-1, 1)] * 3).map(np.array).filter(lambda v: np.linalg.norm(v) > 1e-3)


def test_skew_is_cross_product_and_vee_inverts_it():
    rng = np.random.default_rng(0)
    w, v = rng.normal(size=3), rng.normal(size=3)
    np.testing.assert_allclose(skew(w) @ v, np.cross(w, v), atol=1e-15)
    np.testing.assert_allclose(vee(skew(w)), w, atol=1e-15)


@given(unit, st.floats(0.0, np.pi))
def test_exp_matches_textbook_rodrigues(axis, angle):
    u = axis / np.linalg.norm(axis)
    np.testing.assert_allclose(exp_so3(angle * u), rotation_about(u, angle), atol=1e-14)


@pytest.mark.parametrize(
    "angle", [0.0, 1e-12, 1e-8, 1e-4, 0.3, 1.5, np.pi / 2, 2.5, np.pi - 1e-4, np.pi - 1e-8, np.pi]
)
def test_log_inverts_exp_over_the_whole_range(angle):
    rng = np.random.default_rng(1)
    for _ in range(20):
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        w = angle * u
        w_back = log_so3(exp_so3(w))
        if angle > np.pi - 1e-6:  # at pi, u*pi and -u*pi are the same rotation
            assert np.allclose(w_back, w, atol=1e-7) or np.allclose(w_back, -w, atol=1e-7)
        else:
            np.testing.assert_allclose(w_back, w, atol=1e-12)
        np.testing.assert_allclose(exp_so3(w_back), exp_so3(w), atol=1e-14)
        assert rotation_angle(exp_so3(w)) == pytest.approx(angle, abs=1e-12)


def test_exp_of_random_rotation_logs_round_trip():
    rng = np.random.default_rng(2)
    for _ in range(500):
        R = random_rotation(rng)
        np.testing.assert_allclose(exp_so3(log_so3(R)), R, atol=1e-13)
        assert np.linalg.norm(log_so3(R)) <= np.pi + 1e-15


def test_exp_is_batched():
    rng = np.random.default_rng(3)
    w = rng.normal(size=(4, 5, 3))
    R = exp_so3(w)
    assert R.shape == (4, 5, 3, 3)
    np.testing.assert_allclose(R[2, 3], exp_so3(w[2, 3]), atol=1e-15)


def test_rpy_convention_is_rz_ry_rx():
    roll, pitch, yaw = 0.3, -0.7, 1.9
    expected = (
        rotation_about([0, 0, 1], yaw) @ rotation_about([0, 1, 0], pitch) @ rotation_about([1, 0, 0], roll)
    )
    np.testing.assert_allclose(from_rpy([roll, pitch, yaw]), expected, atol=1e-15)


def test_quaternion_round_trip_and_convention():
    # 90 degrees about z: w = cos(45), z = sin(45)
    q = np.array([np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)])
    np.testing.assert_allclose(from_quat_wxyz(q), rotation_about([0, 0, 1], np.pi / 2), atol=1e-15)
    rng = np.random.default_rng(4)
    for _ in range(200):
        R = random_rotation(rng)
        q = to_quat_wxyz(R)
        assert q[0] >= 0.0
        assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-14)
        np.testing.assert_allclose(from_quat_wxyz(q), R, atol=1e-13)


def test_look_at_optical_axis_and_image_up():
    position, target, up = np.array([1.0, -2.0, 0.5]), np.array([0.2, 0.3, -0.1]), np.array([0.0, 0.0, 1.0])
    R = look_at(position, target, up)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-15)
    assert np.linalg.det(R) == pytest.approx(1.0)
    z = (target - position) / np.linalg.norm(target - position)
    np.testing.assert_allclose(R[:, 2], z, atol=1e-15)
    # world up appears up in the image: -y of the camera has a positive component along up
    assert -R[:, 1] @ up > 0.0
    assert abs(R[:, 0] @ up) < 1e-15  # x (right) is horizontal
    with pytest.raises(ValueError, match="parallel"):
        look_at([0, 0, 0], [0, 0, 1], [0, 0, 1])
    with pytest.raises(ValueError, match="coincides"):
        look_at([1, 1, 1], [1, 1, 1])


def test_geodesic_endpoints_and_constant_speed():
    rng = np.random.default_rng(5)
    R0, R1 = random_rotation(rng), random_rotation(rng)
    np.testing.assert_allclose(geodesic(R0, R1, 0.0), R0, atol=1e-14)
    np.testing.assert_allclose(geodesic(R0, R1, 1.0), R1, atol=1e-13)
    s = np.linspace(0, 1, 11)
    Rs = geodesic(R0, R1, s)
    total = rotation_angle(R0.T @ R1)
    for k in range(10):
        assert rotation_angle(Rs[k].T @ Rs[k + 1]) == pytest.approx(total / 10, abs=1e-12)
