"""Pose of the target in the camera from detected markers, with OpenCV's ``solvePnP``.

``T_co`` maps the object frame to the camera frame (OpenCV axes). The marker centroids are the
centres of the spheres' images, not the projections of the sphere centres (:mod:`sim.detect`).
So a first pose gives the depths that move the centroids to the centres' projections, and the
pose is then refined from those (``SOLVEPNP_ITERATIVE``, Levenberg-Marquardt from the first pose).

The first pose is the previous frame's when given. Otherwise it is the best, by reprojection
error after refinement, of the solutions of ``SOLVEPNP_SQPNP``, ``SOLVEPNP_EPNP`` and both of
``SOLVEPNP_AP3P``: a nearly planar target seen from afar has two poses that explain its image
almost equally well, and SQPNP alone was seen to return the wrong one after a change of the
pixels in the 13th decimal.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from sim.detect import sphere_centre_uv
from vsplan.camera import Camera
from vsplan.errors import SensingError
from vsplan.poses import Pose
from vsplan.rotations import exp_so3, log_so3

__all__ = ["estimate_pose"]

Array = NDArray[np.float64]


_GLOBAL_METHODS = (cv2.SOLVEPNP_SQPNP, cv2.SOLVEPNP_EPNP, cv2.SOLVEPNP_AP3P)


def _best_pose(points_o: Array, uv: Array, K: Array) -> Pose:
    """The candidate pose with the least reprojection error after Levenberg-Marquardt."""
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
            projected, _ = cv2.projectPoints(points_o, rvec, tvec, K, None)
            error = float(np.square(projected - uv).sum())
            if error < best_error:
                best, best_error = Pose(exp_so3(rvec.reshape(3)), tvec.reshape(3)), error
    if best is None:
        raise SensingError("solvePnP found no pose for the detected markers")
    return best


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
