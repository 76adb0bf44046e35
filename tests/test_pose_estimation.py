"""Pose estimation: the warm Gauss-Newton refinement against OpenCV's, and the fallbacks."""

import cv2
import numpy as np
import pytest

import vsplan_sim.pose_estimation
from vsplan.camera import Camera
from vsplan.poses import Pose, after_camera_motion, exp_se3
from vsplan.rotations import exp_so3, log_so3, look_at
from vsplan_sim.pose_estimation import REFINE_STEP_TOL, estimate_pose, refine_pose

CAMERA = Camera(640, 480, 800.0, 760.0, 300.5, 250.25)
POINTS = np.array([[-0.1, -0.1, 0.0], [0.1, -0.1, 0.02], [0.1, 0.1, 0.0], [-0.1, 0.1, -0.03], [0, 0, 0.05]])


def views(rng, n):
    """Random target poses ``T_co`` 0.5-2 m in front of the camera, seen from the side."""
    out = []
    for _ in range(n):
        position = rng.normal(size=3)
        position *= rng.uniform(0.5, 2.0) / np.linalg.norm(position)
        position[2] = -abs(position[2]) - 0.3
        T_oc = Pose(look_at(position, rng.normal(size=3) * 0.02), position)
        out.append(T_oc.inverse())
    return out


def pixels(T_co, noise, rng):
    uv, _ = CAMERA.project(POINTS, T_co.inverse())
    return uv + rng.normal(scale=noise, size=uv.shape)


def opencv_optimum(uv, guess):
    """OpenCV's Levenberg-Marquardt run to convergence (1e-15, 200 iterations) from ``guess``."""
    criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 200, 1e-15)
    rvec, tvec = cv2.solvePnPRefineLM(
        POINTS.reshape(-1, 1, 3), uv.reshape(-1, 1, 2), CAMERA.K, None,
        log_so3(guess.R).reshape(3, 1), guess.t.reshape(3, 1).copy(), criteria,
    )  # fmt: skip
    return Pose(exp_so3(rvec.reshape(3)), tvec.reshape(3))


def squared_error(T_co, uv):
    return float(np.square(CAMERA.project(POINTS, T_co.inverse())[0] - uv).sum())


#: How near the optimum ``refine_pose(..., REFINE_STEP_TOL)`` ends [m, rad] (module docstring).
REFINED_WITHIN = 1e-8


def pixel_jacobian_norm(T_co, h=1e-6):
    """The spectral norm of the pixels' Jacobian [px per m or rad] in the camera's twist at
    ``T_co``, by central differences (an independent computation of ``J = K2 L``)."""

    def uv(xi):
        return CAMERA.project(POINTS, after_camera_motion(T_co, xi).inverse())[0].ravel()

    J = np.column_stack([(uv(h * e) - uv(-h * e)) / (2 * h) for e in np.eye(6)])
    return float(np.linalg.norm(J, 2))


@pytest.mark.parametrize("noise", [0.0, 0.5])
def test_refinement_from_a_frame_away_reaches_the_least_squares_pose(noise):
    """From the true pose moved by a control period's worth of motion (2 mm, 5 mrad), the
    refinement lands on the true pose without noise, and with 0.5 px of noise on the pose that
    OpenCV's LM reaches when run to convergence, with a reprojection error at least as small
    (OpenCV's LM stops a few 1e-6 short of the optimum)."""
    rng = np.random.default_rng(3)
    for T_co in views(rng, 50):
        uv = pixels(T_co, noise, rng)
        guess = exp_se3(np.concatenate([rng.normal(size=3) * 2e-3, rng.normal(size=3) * 5e-3])) @ T_co
        refined = refine_pose(CAMERA, POINTS, uv, guess, REFINE_STEP_TOL)
        assert refined is not None
        reference = T_co if noise == 0.0 else opencv_optimum(uv, T_co)
        tol = 1e-8 if noise == 0.0 else 1e-5
        np.testing.assert_allclose(refined.t, reference.t, atol=tol)
        np.testing.assert_allclose(refined.R, reference.R, atol=tol)
        # The refinement ends within about 1e-8 m or rad of the optimum (module docstring), where
        # the squared error is flat to first order: it may exceed the optimum's by |J dx|^2.
        slack = (pixel_jacobian_norm(refined) * REFINED_WITHIN) ** 2
        assert squared_error(refined, uv) <= squared_error(reference, uv) + slack


@pytest.mark.parametrize("noise", [0.0, 0.5])
def test_a_frames_refinement_lands_near_the_least_squares_pose(noise):
    """The loop's refinement (steps until one is below ``ACCEPT_STEP``, 5e-3) from a frame away:
    within 2e-4 m or rad of the least-squares pose (Gauss-Newton's next step would be about the
    square of the last), its squared reprojection error at most 0.005 px^2 above the optimum's
    (summed over the 5 points), and without noise closer to the true pose than the guess by a
    factor of 20."""
    rng = np.random.default_rng(3)
    for T_co in views(rng, 100):
        uv = pixels(T_co, noise, rng)
        guess = exp_se3(np.concatenate([rng.normal(size=3) * 2e-3, rng.normal(size=3) * 5e-3])) @ T_co
        refined = refine_pose(CAMERA, POINTS, uv, guess)
        optimum = T_co if noise == 0.0 else opencv_optimum(uv, T_co)
        distance = max(np.abs(refined.t - optimum.t).max(), np.abs(refined.R - optimum.R).max())
        assert distance < 2e-4
        assert squared_error(refined, uv) <= squared_error(optimum, uv) + 0.005
        if noise == 0.0:
            assert distance * 20 < max(np.abs(guess.t - T_co.t).max(), np.abs(guess.R - T_co.R).max())


def test_a_guess_behind_the_camera_is_not_refined():
    T_co = views(np.random.default_rng(0), 1)[0]
    uv = pixels(T_co, 0.0, np.random.default_rng(1))
    behind = Pose(T_co.R, T_co.t * np.array([1.0, 1.0, -1.0]))
    assert refine_pose(CAMERA, POINTS, uv, behind) is None


def test_estimate_pose_falls_back_to_opencv_when_the_refinement_gives_up(monkeypatch):
    rng = np.random.default_rng(5)
    T_co = views(rng, 1)[0]
    uv = pixels(T_co, 0.3, rng)
    guess = exp_se3(np.full(6, 1e-3)) @ T_co
    fast, _ = estimate_pose(CAMERA, POINTS, uv, 0.0, guess)
    monkeypatch.setattr(vsplan_sim.pose_estimation, "refine_pose", lambda *args: None)
    fallback, _ = estimate_pose(CAMERA, POINTS, uv, 0.0, guess)
    np.testing.assert_allclose(fallback.t, fast.t, atol=1e-5)  # OpenCV's LM stops less close
    np.testing.assert_allclose(fallback.R, fast.R, atol=1e-5)
    cold, _ = estimate_pose(CAMERA, POINTS, uv)  # teaching: the global solvers, no guess
    np.testing.assert_allclose(cold.t, fast.t, atol=1e-5)


def test_the_point_reflection_of_a_planar_pose_is_never_chosen(monkeypatch):
    """A planar target's pose and its reflection through the camera centre (depths negated, a
    rotation again) project to the same pixels; offered first, the reflection is refused."""
    planar = np.array(
        [[0.0158, -0.0599, 0.0], [0.0204, 0.0073, 0.0], [-0.0615, 0.1131, 0.0], [0.0948, 0.0306, 0.0]]
    )
    T_co = Pose(exp_so3([0.2, -0.1, 0.4]), np.array([0.02, -0.01, 0.26]))
    r1, r2 = T_co.R[:, 0], T_co.R[:, 1]
    mirror = Pose(np.column_stack([-r1, -r2, np.cross(r1, r2)]), -T_co.t)
    assert np.all(mirror.transform(planar)[:, 2] < 0.0)
    uv = CAMERA.project_camera(T_co.transform(planar))[0]
    np.testing.assert_allclose(CAMERA.project_camera(mirror.transform(planar))[0], uv, atol=1e-9)
    candidates = (
        [log_so3(P.R).reshape(3, 1) for P in (mirror, T_co)],
        [P.t.reshape(3, 1) for P in (mirror, T_co)],
    )
    monkeypatch.setattr(cv2, "solvePnPGeneric", lambda *a, **k: (2, *candidates, None))
    best = vsplan_sim.pose_estimation._best_pose(planar.reshape(-1, 1, 3), uv.reshape(-1, 1, 2), CAMERA.K)
    np.testing.assert_allclose(best.t, T_co.t, atol=1e-6)
    np.testing.assert_allclose(best.R, T_co.R, atol=1e-6)
