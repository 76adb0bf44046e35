import numpy as np
import pytest
from reference import expm, random_rotation

from vsplan.poses import (
    Pose,
    after_camera_motion,
    exp_se3,
    interpolate,
    log_se3,
    pose_from_vector,
    pose_vector,
)
from vsplan.rotations import rotation_angle, skew


def random_pose(rng):
    return Pose(random_rotation(rng), rng.normal(size=3))


def test_compose_inverse_and_transform():
    rng = np.random.default_rng(0)
    A, B = random_pose(rng), random_pose(rng)
    p = rng.normal(size=(5, 3))
    np.testing.assert_allclose((A @ B).transform(p), A.transform(B.transform(p)), atol=1e-13)
    np.testing.assert_allclose((A @ A.inverse()).as_matrix(), np.eye(4), atol=1e-14)
    np.testing.assert_allclose(A.as_matrix() @ B.as_matrix(), (A @ B).as_matrix(), atol=1e-14)


def test_pose_arrays_are_read_only():
    T = Pose.identity()
    with pytest.raises(ValueError):
        T.t[0] = 1.0


@pytest.mark.parametrize("angle", [0.0, 1e-9, 1e-5, 1e-3, 0.5, 2.0, np.pi - 1e-6, np.pi])
def test_exp_se3_matches_the_matrix_exponential(angle):
    rng = np.random.default_rng(1)
    for _ in range(10):
        u = rng.normal(size=3)
        xi = np.concatenate([rng.normal(size=3), angle * u / np.linalg.norm(u)])
        X = np.zeros((4, 4))
        X[:3, :3], X[:3, 3] = skew(xi[3:]), xi[:3]
        np.testing.assert_allclose(exp_se3(xi).as_matrix(), expm(X), atol=1e-12)


@pytest.mark.parametrize("angle", [0.0, 1e-9, 1e-5, 1e-3, 0.5, 2.0, np.pi - 1e-5])
def test_log_se3_inverts_exp_se3(angle):
    rng = np.random.default_rng(2)
    for _ in range(10):
        u = rng.normal(size=3)
        xi = np.concatenate([rng.normal(size=3), angle * u / np.linalg.norm(u)])
        np.testing.assert_allclose(log_se3(exp_se3(xi)), xi, atol=1e-9)


def test_exp_se3_is_a_constant_body_twist():
    # Integrating T' = T [xi] in many small steps (first order) converges to T exp(xi).
    xi = np.array([0.3, -0.2, 0.5, 0.4, -0.9, 0.2])
    T, n = Pose.identity(), 20000
    for _ in range(n):
        T = T @ Pose(np.eye(3) + skew(xi[3:] / n), xi[:3] / n)
    np.testing.assert_allclose(T.t, exp_se3(xi).t, atol=1e-3)
    assert rotation_angle(T.R.T @ exp_se3(xi).R) < 1e-3


def test_pose_vector_round_trip_and_zero_at_desired():
    rng = np.random.default_rng(3)
    T_star, T = random_pose(rng), random_pose(rng)
    np.testing.assert_allclose(pose_vector(T_star, T_star), np.zeros(6), atol=1e-15)
    P = pose_vector(T, T_star)
    back = pose_from_vector(P, T_star)
    np.testing.assert_allclose(back.as_matrix(), T.as_matrix(), atol=1e-13)
    # P's translation is the camera centre in the desired camera frame
    np.testing.assert_allclose(P[:3], T_star.inverse().transform(T.t), atol=1e-13)


def test_interpolate_endpoints_and_straight_line():
    rng = np.random.default_rng(4)
    A, B = random_pose(rng), random_pose(rng)
    np.testing.assert_allclose(interpolate(A, B, 0.0).as_matrix(), A.as_matrix(), atol=1e-14)
    np.testing.assert_allclose(interpolate(A, B, 1.0).as_matrix(), B.as_matrix(), atol=1e-13)
    np.testing.assert_allclose(interpolate(A, B, 0.25).t, 0.75 * A.t + 0.25 * B.t, atol=1e-15)
    half = interpolate(A, B, 0.5).R
    assert rotation_angle(A.R.T @ half) == pytest.approx(rotation_angle(half.T @ B.R), abs=1e-12)


def test_after_camera_motion_is_the_inverse_exponential_composed():
    rng = np.random.default_rng(7)
    for scale in (1e-7, 1e-3, 0.5, 2.0):
        T = Pose(random_rotation(rng), rng.normal(size=3))
        xi = rng.normal(size=6) * scale
        moved = after_camera_motion(T, xi)
        expected = exp_se3(xi).inverse() @ T
        np.testing.assert_allclose(moved.R, expected.R, atol=1e-14)
        np.testing.assert_allclose(moved.t, expected.t, atol=1e-14)
