"""Pinhole camera, eq. (1)-(4) of the paper.

Conventions:

- Camera frame: x right, y down, z forward (OpenCV). A point ``X_c = [X, Y, Z]`` [m] in the
  camera frame has normalized coordinates ``xy = [X/Z, Y/Z]`` and depth ``Z``.
- Pixels ``uv = [u, v]`` [px]: ``u = fx*x + skew*y + cx``, ``v = fy*y + cy``, i.e.
  ``[u, v, 1] = K [x, y, 1]`` with ``K = [[fx, skew, cx], [0, fy, cy], [0, 0, 1]]``. The paper's
  ``alpha = fx``, ``-alpha cot(theta) = skew``, ``beta / sin(theta) = fy``, ``u0, v0 = cx, cy``.
- Pixel index convention of OpenCV: the centre of pixel (row i, column j) is at ``u = j, v = i``.
  The image spans ``0 <= u <= width`` and ``0 <= v <= height``; the margin of a pixel to the
  border is ``min(u, W - u, v, H - v)`` [px], negative outside the image.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vsplan.errors import InputError
from vsplan.poses import Pose

__all__ = ["MAX_IMAGE_SIZE", "Camera", "camera_points"]

#: Largest image side [px] (offscreen OpenGL buffers are limited to about this).
MAX_IMAGE_SIZE = 8192

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Camera:
    """Intrinsics [px] and image size [px] of a pinhole camera (see the module docstring)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    skew: float = 0.0

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            value = getattr(self, name)
            if (
                isinstance(value, bool)
                or not isinstance(value, int | np.integer)
                or not 0 < value <= MAX_IMAGE_SIZE
            ):
                raise InputError(
                    f"camera.{name}", value, f"a positive integer number of pixels <= {MAX_IMAGE_SIZE}"
                )
        for name in ("fx", "fy", "cx", "cy", "skew"):
            value = getattr(self, name)
            if isinstance(value, bool) or not np.isfinite(float(value)):
                raise InputError(f"camera.{name}", value, "a finite number")
            object.__setattr__(self, name, float(value))
        for name in ("fx", "fy"):
            if getattr(self, name) <= 0.0:
                raise InputError(f"camera.{name}", getattr(self, name), "a positive focal length [px]")
        if not 0.0 < self.cx < self.width:
            raise InputError("camera.cx", self.cx, f"a principal point inside the image (0, {self.width})")
        if not 0.0 < self.cy < self.height:
            raise InputError("camera.cy", self.cy, f"a principal point inside the image (0, {self.height})")

    @property
    def K(self) -> Array:
        """The 3x3 intrinsic matrix."""
        return np.array([[self.fx, self.skew, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def uv_from_xy(self, xy: ArrayLike) -> Array:
        """Pixels (..., 2) of normalized coordinates (..., 2)."""
        xy = np.asarray(xy, dtype=float)
        x, y = xy[..., 0], xy[..., 1]
        uv = np.empty(xy.shape)
        uv[..., 0] = self.fx * x + self.skew * y + self.cx
        uv[..., 1] = self.fy * y + self.cy
        return uv

    def xy_from_uv(self, uv: ArrayLike) -> Array:
        """Normalized coordinates (..., 2) of pixels (..., 2)."""
        uv = np.asarray(uv, dtype=float)
        xy = np.empty(uv.shape)
        xy[..., 1] = y = (uv[..., 1] - self.cy) / self.fy
        xy[..., 0] = (uv[..., 0] - self.cx - self.skew * y) / self.fx
        return xy

    def project(self, points_w: ArrayLike, T_wc: Pose) -> tuple[Array, Array]:
        """Pixels ``uv`` (N, 2) and depths ``Z`` (N,) [m] of world points (N, 3).

        Points with ``Z <= 0`` are behind the camera; their ``uv`` is meaningless (callers
        check ``Z``; :meth:`margins` does).
        """
        return self.project_batch(points_w, T_wc.R, T_wc.t)

    def project_batch(self, points_w: ArrayLike, R_wc: ArrayLike, t_wc: ArrayLike) -> tuple[Array, Array]:
        """:meth:`project` for a batch of camera poses: ``R_wc`` (..., 3, 3), ``t_wc`` (..., 3).

        Returns ``uv`` (..., N, 2) [px] and ``Z`` (..., N) [m].
        """
        d = np.asarray(points_w, dtype=float) - np.asarray(t_wc, dtype=float)[..., None, :]
        return self.project_camera(d @ np.asarray(R_wc, dtype=float))  # X_c = R_wc^T (M - t)

    def project_camera(self, X_c: ArrayLike) -> tuple[Array, Array]:
        """Pixels ``uv`` (..., 2) [px] and depths ``Z`` (...) [m] of camera-frame points (..., 3)."""
        X_c = np.asarray(X_c, dtype=float)
        Z = X_c[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            x, y = X_c[..., 0] / Z, X_c[..., 1] / Z
        uv = np.empty((*X_c.shape[:-1], 2))
        uv[..., 0] = self.fx * x + self.skew * y + self.cx
        uv[..., 1] = self.fy * y + self.cy
        return uv, Z

    def frustum(self, T_wc: Pose, depth: float) -> Array:
        """The image's corners ``(0, 0), (W, 0), (W, H), (0, H)`` seen at ``depth`` [m] from
        the camera at ``T_wc``: world points (4, 3), the far face of its viewing frustum."""
        corners = np.array([[0.0, 0.0], [self.width, 0.0], [self.width, self.height], [0.0, self.height]])
        xy = self.xy_from_uv(corners)
        return T_wc.transform(np.column_stack([xy, np.ones(4)]) * depth)

    def margin(self, uv: ArrayLike) -> Array:
        """``min(u, W - u, v, H - v)`` [px] of pixels (..., 2); negative outside the image."""
        uv = np.asarray(uv, dtype=float)
        u, v = uv[..., 0], uv[..., 1]
        return np.minimum(np.minimum(u, self.width - u), np.minimum(v, self.height - v))

    def margins(self, points_w: ArrayLike, T_wc: Pose) -> Array:
        """Margin [px] (N,) of each world point seen from ``T_wc``; ``-inf`` behind the camera."""
        return self.margins_batch(points_w, T_wc.R, T_wc.t)

    def margins_batch(self, points_w: ArrayLike, R_wc: ArrayLike, t_wc: ArrayLike) -> Array:
        """:meth:`margins` for a batch of poses (see :meth:`project_batch`), shape (..., N)."""
        uv, Z = self.project_batch(points_w, R_wc, t_wc)
        with np.errstate(invalid="ignore"):
            return np.where(Z > 0.0, self.margin(uv), -np.inf)

    def to_dict(self) -> dict[str, float | int]:
        return {
            "width": self.width,
            "height": self.height,
            "fx": self.fx,
            "fy": self.fy,
            "cx": self.cx,
            "cy": self.cy,
            "skew": self.skew,
        }


def camera_points(points_w: Array, R_wc: Array, t_wc: Array) -> Array:
    """Camera-frame points ``X_c = R_wc^T (M - t_wc)`` (B, N, 3) [m] of ``points_w`` (N, 3) [m]
    seen from B poses ``R_wc`` (B, 3, 3), ``t_wc`` (B, 3) [m]: a view of a (3, B, N) array, so
    that each coordinate ``X_c[..., j]`` is contiguous. One matrix product for all poses
    (``(M - t) @ R`` as B products of small matrices costs 1.5-2x more from 16 points or 1000
    poses, measured on this project's machine); the same points to rounding (4e-16 m)."""
    B, N = len(R_wc), len(points_w)
    X3 = (R_wc.transpose(2, 0, 1).reshape(3 * B, 3) @ points_w.T).reshape(3, B, N)  # column j of R^T M
    X3 -= np.einsum("bi,bij->jb", t_wc, R_wc)[:, :, None]
    return X3.transpose(1, 2, 0)
