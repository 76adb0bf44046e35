"""The interaction matrix of point features (see :mod:`vsplan.servo` for the conventions)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vsplan.camera import Camera
from vsplan.errors import check_choice

__all__ = ["image_velocity", "interaction_matrix", "point_interaction"]

#: The calibration parameters, in the order of ``image_velocity``'s ``scale``.
CALIBRATION = ("fx", "fy", "cx", "cy")

Array = NDArray[np.float64]


def point_interaction(xy: ArrayLike, Z: ArrayLike) -> Array:
    """``L`` (..., 2N, 6) of points at normalized coordinates ``xy`` (..., N, 2) and depths ``Z``
    (..., N) [m].

    For one point: ``[[-1/Z, 0, x/Z, x y, -(1 + x^2), y], [0, -1/Z, y/Z, 1 + y^2, -x y, -x]]``.
    """
    xy = np.asarray(xy, dtype=float)
    x, y = xy[..., 0], xy[..., 1]
    iz = 1.0 / np.asarray(Z, dtype=float)
    L = np.zeros((*x.shape, 2, 6))
    L[..., 0, 0] = L[..., 1, 1] = -iz
    L[..., 0, 2], L[..., 1, 2] = x * iz, y * iz
    L[..., 0, 3] = x * y
    L[..., 1, 4] = -L[..., 0, 3]
    L[..., 0, 4], L[..., 1, 3] = -1.0 - x * x, 1.0 + y * y
    L[..., 0, 5], L[..., 1, 5] = y, -x
    return L.reshape(*x.shape[:-1], -1, 6)


def interaction_matrix(
    kind: str, xy: Array, Z: Array, xy_star: Array, Z_star: Array, L_star: Array | None = None
) -> Array:
    """``L`` at the ``current`` features, at the ``desired`` ones, or the ``mean`` of both;
    ``L_star``, if given, is the one at the desired features (not computed again)."""
    if kind == "current":
        return point_interaction(xy, Z)
    L_star = point_interaction(xy_star, Z_star) if L_star is None else L_star
    if kind == "desired":
        return L_star
    check_choice("servo.interaction", kind, ("current", "desired", "mean"))
    return 0.5 * (point_interaction(xy, Z) + L_star)


def image_velocity(camera: Camera, uv: Array, Z: Array, v: Array, scale: Array | None = None) -> Array:
    """Pixel velocities (S, N, 2) [px/s] of features ``uv`` (S, N, 2) at depths ``Z`` (S, N) seen
    by ``camera`` when it moves with twists ``v`` (S, 6) (camera frame, [m/s, rad/s]): ``K L v``
    with the rows of :func:`point_interaction` written out, so that many cameras are evaluated
    at once without building their (S, 2N, 6) matrices.

    With ``scale`` (V, 4), for V cameras at once whose ``fx, fy, cx, cy`` are ``camera``'s times
    those factors: shape (V, S, N, 2)."""
    du, dv = image_velocity_t(camera, uv[..., 0].T, uv[..., 1].T, Z.T, v, scale)
    out = np.stack([du, dv], axis=-1).swapaxes(-2, -3)
    return out[0] if scale is None else out


def image_velocity_t(
    camera: Camera, u: Array, v_px: Array, Z: Array, v: Array, scale: Array | None = None
) -> tuple[Array, Array]:
    """:func:`image_velocity` with the samples as the inner axis (numpy is several times faster
    so): pixels ``u``, ``v_px`` and depths ``Z`` (N, S); the two components (V, N, S)."""
    c = camera
    if scale is None:  # one camera: its own parameters (the observer's case, every frame)
        fx, fy, cx, cy = c.fx, c.fy, c.cx, c.cy
    else:
        k = np.asarray(scale, dtype=float)
        fx, fy, cx, cy = (k[:, j, None, None] * getattr(c, name) for j, name in enumerate(CALIBRATION))
    y = (v_px - cy) / fy
    x = (u - cx - c.skew * y) / fx
    iz = 1.0 / Z
    vx, vy, vz, wx, wy, wz = np.ascontiguousarray(np.asarray(v, dtype=float).T)
    xy = x * y
    dx = (x * vz - vx) * iz + xy * wx - (1.0 + x * x) * wy + y * wz
    dy = (y * vz - vy) * iz + (1.0 + y * y) * wx - xy * wy - x * wz
    du, dv = fx * dx + c.skew * dy, fy * dy
    return (du[None], dv[None]) if scale is None else (du, dv)
