import numpy as np
import pytest
from reference import random_rotation

from vsplan.errors import InputError
from vsplan.planning.straight import StraightPath, potential_field_steps
from vsplan.poses import Pose, pose_vector
from vsplan.rotations import rotation_angle


def _path(seed=0):
    rng = np.random.default_rng(seed)
    return StraightPath(
        Pose(random_rotation(rng), rng.normal(size=3)), Pose(random_rotation(rng), rng.normal(size=3))
    )


def test_eq11_iterates_shrink_by_gamma_along_one_direction():
    P0 = np.array([0.5, -0.3, 0.2, 0.1, 0.4, -0.2])
    gamma = 0.013
    P = potential_field_steps(P0, gamma)
    n0 = np.linalg.norm(P0)
    assert len(P) == int(np.ceil(n0 / gamma)) + 1
    np.testing.assert_allclose(P[-1], 0.0, atol=0)
    norms = np.linalg.norm(P, axis=1)
    np.testing.assert_allclose(-np.diff(norms)[:-1], gamma, atol=1e-12)
    assert norms[-2] <= gamma
    # every iterate lies on the segment from P0 to 0
    np.testing.assert_allclose(P, np.outer(norms / n0, P0), atol=1e-12)


def test_sigmas_and_poses_start_and_end_exactly():
    path = _path()
    sig = path.sigmas(0.05)
    assert sig[0] == 0.0 and sig[-1] == 1.0
    assert np.all(np.diff(sig) > 0)
    np.testing.assert_allclose(path.pose(0.0).as_matrix(), path.T_wc_initial.as_matrix(), atol=1e-13)
    np.testing.assert_allclose(path.pose(1.0).as_matrix(), path.T_wc_desired.as_matrix(), atol=1e-13)


def test_poses_match_eq11_iterates():
    path = _path(1)
    gamma = 0.02
    P = potential_field_steps(path.P0, gamma)
    for s, P_i in zip(path.sigmas(gamma), P, strict=True):
        np.testing.assert_allclose(pose_vector(path.pose(s), path.T_wc_desired), P_i, atol=1e-10)


def test_translation_is_a_straight_line_and_rotation_the_geodesic():
    path = _path(2)
    s = np.linspace(0, 1, 9)
    t = path.position(s)
    d = path.T_wc_desired.t - path.T_wc_initial.t
    for k in range(9):
        np.testing.assert_allclose(np.cross(t[k] - path.T_wc_initial.t, d), 0.0, atol=1e-13)
    R = path.rotation(s)
    total = rotation_angle(path.T_wc_initial.R.T @ path.T_wc_desired.R)
    for k in range(8):
        assert rotation_angle(R[k].T @ R[k + 1]) == pytest.approx(total / 8, abs=1e-12)


def test_identical_poses_give_one_waypoint_and_bad_gamma_is_refused():
    T = Pose.identity()
    np.testing.assert_array_equal(StraightPath(T, T).sigmas(0.01), [0.0])
    with pytest.raises(InputError, match=r"planner\.step"):
        _path().sigmas(0.0)


def test_closed_form_sigmas_are_the_eq11_iterates():
    rng = np.random.default_rng(7)
    for k in range(300):
        path = _path(k)
        n0 = np.linalg.norm(path.P0)
        gamma = n0 / rng.integers(1, 400) if k % 3 == 0 else rng.uniform(0.002, 0.5)  # exact divisors too
        P = potential_field_steps(path.P0, gamma)
        sig = path.sigmas(gamma)
        iterated = 1.0 - np.linalg.norm(P, axis=1) / n0
        if len(P) == len(sig) + 1:  # ||P_0|| a multiple of gamma: the loop's rounding adds a step
            assert 1.0 - iterated[-2] < 1e-12, (k, gamma)  # to within 1e-12 of the end
            iterated = np.delete(iterated, -2)
        assert len(sig) == len(iterated), (k, gamma)
        np.testing.assert_allclose(sig, iterated, atol=1e-12)
        assert sig[0] == 0.0 and sig[-1] == 1.0


def test_rodrigues_rotations_and_camera_points_match_matrix_exponentials():
    from vsplan.rotations import exp_so3

    for seed in range(5):
        path = _path(seed)
        s = np.linspace(0.0, 1.0, 101)
        reference = path.T_wc_desired.R @ exp_so3((1.0 - s)[:, None] * path.P0[3:])  # eq. (11)'s rotation
        np.testing.assert_allclose(path.rotation(s), reference, atol=1e-14)
        assert path.rotation(0.3).shape == (3, 3) and path.rotation(s.reshape(1, 101)).shape == (1, 101, 3, 3)
        rng = np.random.default_rng(seed)
        t, M = rng.normal(size=(101, 3)), rng.normal(size=(101, 3))
        X_c = np.einsum("sji,sj->si", reference, M - t)  # R^T (M - t)
        np.testing.assert_allclose(path.camera_points(s, t, M), X_c, atol=1e-14)
        angle = rotation_angle(path.rotation(0.2).T @ path.rotation(0.7))
        assert path.angle(0.2, 0.7) == pytest.approx(angle, abs=1e-12)
