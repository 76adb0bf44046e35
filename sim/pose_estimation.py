"""Pose of the target in the camera from detected markers, with OpenCV's ``solvePnP``.

``T_co`` maps the object frame to the camera frame (OpenCV axes). The marker centroids are the
centres of the spheres' images, not the projections of the sphere centres (:mod:`vsplan_sim.detect`).
So a first pose gives the depths that move the centroids to the centres' projections, and the
pose is then refined from those (``SOLVEPNP_ITERATIVE``, Levenberg-Marquardt from the first pose).

With a guess (in the loop: the previous frame's pose moved by the camera's motion since), the pose
is refined from it by Gauss-Newton on the reprojection error [px] (the interaction matrix of
the points is the Jacobian of their pixels in the camera's twist; :func:`refine_pose`). Measured
along ``paper`` (rendered): the steps shrink about 1000-fold each (median 2e-3, 3e-6, 3e-9 m or
rad; the second at most 5e-5), as Gauss-Newton's do near a small-residual optimum. So a frame
takes one step (:data:`ACCEPT_STEP`): the estimate is then within about the next step's size of
the least-squares pose (along ``paper`` median 1.1e-6, at most 1.7e-5 m or rad; OpenCV's
Levenberg-Marquardt stops 9e-7 m from it there, 3e-6 with 0.5 px of pixel noise even with a
tolerance of 1e-15), a thousandth of how far the pixels move it from frame to frame, and the
next frame starts from it. A step
larger than :data:`ACCEPT_STEP` (a guess far off) is followed by more, until one is below it;
:func:`refine_pose` with ``tol = REFINE_STEP_TOL`` runs to the optimum (within about 1e-8,
tested). A guess from which it does not converge in :data:`MAX_REFINE_STEPS` steps is refined
by ``SOLVEPNP_ITERATIVE`` instead.

Without one (teaching), the first pose is the best, by reprojection error after refinement, of
the solutions of ``SOLVEPNP_SQPNP``, ``SOLVEPNP_EPNP`` and both of ``SOLVEPNP_AP3P``: a nearly
planar target seen from afar has two poses that explain its image almost equally well, and
SQPNP alone was seen to return the wrong one after a change of the pixels in the 13th decimal.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from vsplan.camera import Camera
from vsplan.errors import SensingError
from vsplan.linalg import solve
from vsplan.poses import Pose, after_camera_motion
from vsplan.rotations import exp_so3, log_so3
from vsplan.servo import point_interaction
from vsplan_sim.detect import sphere_centre_uv

__all__ = ["estimate_pose", "refine_pose"]

Array = NDArray[np.float64]


_GLOBAL_METHODS = (cv2.SOLVEPNP_SQPNP, cv2.SOLVEPNP_EPNP, cv2.SOLVEPNP_AP3P)


def _best_pose(points_o: Array, uv: Array, K: Array) -> Pose:
    """The candidate pose with the least reprojection error after Levenberg-Marquardt, of those
    that put every point in front of the camera: a pose and its point reflection through the
    camera centre (every depth negated) project the points to the same pixels, and OpenCV's
    solvers can return the reflection (random_panda_s1_026's initial view, a planar target 0.26 m
    away: the reflection's error was the least, by 2e-11 px^2; tests/test_pose_estimation.py)."""
    best, best_error = None, np.inf
    for method in _GLOBAL_METHODS:
        try:
            count, rvecs, tvecs, _ = cv2.solvePnPGeneric(points_o, uv, K, None, flags=method)
        except cv2.error:
            continue
        for rvec, tvec in zip(rvecs[:count], tvecs[:count], strict=True):
            if not (np.all(np.isfinite(rvec)) and np.all(np.isfinite(tvec))):
                continue
            rvec, tvec = cv2.solvePnPRefineLM(points_o, uv, K, None, rvec.copy(), tvec.copy())
            pose = Pose(exp_so3(rvec.reshape(3)), tvec.reshape(3))
            if np.any(pose.transform(points_o.reshape(-1, 3))[:, 2] <= 0.0):
                continue
            projected, _ = cv2.projectPoints(points_o, rvec, tvec, K, None)
            error = float(np.square(projected - uv).sum())
            if error < best_error:
                best, best_error = pose, error
    if best is None:
        raise SensingError("solvePnP found no pose for the detected markers")
    return best


#: Gauss-Newton steps of :func:`refine_pose` at most; the step [m, rad] that ends a frame's
#: refinement (the next would be about its square: see the module docstring), and the one that
#: ends it at the optimum.
MAX_REFINE_STEPS = 5
ACCEPT_STEP = 5e-3
REFINE_STEP_TOL = 1e-5


def refine_pose(
    camera: Camera, points_o: Array, uv: Array, T_co: Pose, tol: float = ACCEPT_STEP
) -> Pose | None:
    """``T_co`` refined to the least squared reprojection error of ``points_o`` (N, 3) [m] onto
    the pixels ``uv`` (N, 2) with ``camera``, by Gauss-Newton from the guess: each step solves
    ``J xi = uv - uv(T)`` in the least-squares sense (``J = K2 L``, ``L`` the points'
    interaction matrix: their pixels move by ``J xi`` when the camera moves by the twist
    ``xi``) and moves the camera by it, ``T_co <- exp(xi)^-1 T_co``
    (:func:`vsplan.poses.after_camera_motion`), until a step is below ``tol`` [m, rad] (a frame's
    refinement, :data:`ACCEPT_STEP`; :data:`REFINE_STEP_TOL` for the optimum).
    ``None`` when it does not converge in :data:`MAX_REFINE_STEPS` steps or a point is behind
    the camera."""
    K2 = np.array([[camera.fx, camera.skew], [0.0, camera.fy]])
    centre = np.array([camera.cx, camera.cy])
    n = len(points_o)
    for _ in range(MAX_REFINE_STEPS):
        X = points_o @ T_co.R.T + T_co.t
        Z = X[:, 2]
        if np.any(Z <= 0.0):
            return None
        xy = X[:, :2] / Z[:, None]
        J = (K2 @ point_interaction(xy, Z).reshape(n, 2, 6)).reshape(2 * n, 6)
        try:  # the normal equations: J has full rank for 4 points in general position
            xi = solve(J.T @ J, J.T @ (uv - xy @ K2.T - centre).ravel())
        except np.linalg.LinAlgError:
            return None
        if not np.all(np.isfinite(xi)):
            return None
        T_co = after_camera_motion(T_co, xi)
        if np.abs(xi).max() < tol:
            return T_co
    return None


def estimate_pose(
    camera: Camera,
    points_o: ArrayLike,
    uv: ArrayLike,
    marker_radius: float = 0.0,
    guess: Pose | None = None,
) -> tuple[Pose, Array]:
    """``T_co`` and the marker centres' projections (N, 2) [px] from centroids ``uv`` (N, 2).

    ``guess`` (e.g. the previous frame's ``T_co``) replaces the global first solve. Needs at least
    4 points; raises :class:`~vsplan.errors.SensingError` when OpenCV fails or the estimate puts
    a point behind the camera.
    """
    points_o = np.ascontiguousarray(points_o, dtype=np.float64).reshape(-1, 1, 3)
    uv = np.ascontiguousarray(uv, dtype=np.float64).reshape(-1, 2)
    if len(uv) < 4 or not np.isfinite(uv).all():
        found = int(np.isfinite(uv).all(axis=-1).sum())
        raise SensingError(f"pose estimation needs at least 4 detected points, got {found}")
    K = camera.K
    try:
        first = _best_pose(points_o, uv.reshape(-1, 1, 2), K) if guess is None else guess
        Z = first.transform(points_o.reshape(-1, 3))[:, 2]
        if np.any(Z <= marker_radius):
            raise SensingError("pose estimate puts a target point behind the camera")
        centres = sphere_centre_uv(camera, uv, Z, marker_radius) if marker_radius > 0.0 else uv
        refined = None if guess is None else refine_pose(camera, points_o.reshape(-1, 3), centres, guess)
        if refined is not None:
            return refined, centres
        rvec, tvec = log_so3(first.R).reshape(3, 1), first.t.reshape(3, 1).copy()
        ok, rvec, tvec = cv2.solvePnP(
            points_o,
            np.ascontiguousarray(centres.reshape(-1, 1, 2)),
            K,
            None,
            rvec,
            tvec,
            True,
            cv2.SOLVEPNP_ITERATIVE,
        )
    except cv2.error as e:
        raise SensingError(f"solvePnP failed: {e.msg or e}") from None
    if not ok:
        raise SensingError("solvePnP could not refine the pose of the detected markers")
    T_co = Pose(exp_so3(rvec.reshape(3)), tvec.reshape(3))
    if np.any(T_co.transform(points_o.reshape(-1, 3))[:, 2] <= 0.0):
        raise SensingError("pose estimate puts a target point behind the camera")
    return T_co, centres
