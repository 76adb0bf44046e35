"""Depth: every point at least ``depth_min`` [m] in front of the camera.

``Z = r3 . (M - t) >= d`` with ``r3`` the optical axis (third column of ``R_wc``), i.e. the row
``r3 . t <= r3 . M - d``. It also keeps the visibility rows exact (they assume ``Z > 0``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from vsplan.constraints.base import LinearRows, PointConstraint
from vsplan.constraints.kinds import ConstraintRequest, ConstraintSpec
from vsplan.linalg import row_min

__all__ = ["KIND", "DepthConstraint"]

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class DepthConstraint(PointConstraint):
    """Each of ``points_w`` (N, 3) [m] at depth ``>= depth_min`` [m]."""

    points_w: Array
    depth_min: float
    group: str = "depth"

    def rows(self, R_wc: Array) -> LinearRows:
        r3 = np.asarray(R_wc)[..., :, 2]  # (..., 3), unit norm
        n = len(self.points_w)
        G = np.repeat(r3[..., None, :], n, axis=-2)
        h = np.einsum("...i,ki->...k", r3, self.points_w) - self.depth_min
        return LinearRows(G, h)

    #: Rows per point: row k is that of point k.
    rows_per_point: ClassVar[int] = 1

    def residual(self, R_wc: Array, t: Array) -> Array:
        """``G t - h`` (..., N) of :meth:`rows`, for positions ``t`` (..., 3) [m]."""
        r3 = np.asarray(R_wc)[..., :, 2]
        along = (r3 * np.asarray(t, dtype=float)).sum(axis=-1)
        return along[..., None] - (r3 @ self.points_w.T - self.depth_min)

    def residual_camera(self, X_c: Array) -> Array:
        """``G t - h`` (..., n) of points given in the camera frame, ``X_c`` (..., n, 3) [m]."""
        return self.depth_min - X_c[..., 2]

    def point_normals(self, R_wc: Array) -> tuple[Array, Array]:
        """The unit normal ``r3`` (..., 1, 3) and the constant ``depth_min`` (..., 1): the row of
        any point ``M`` is ``r3 . (t - M) + depth_min <= 0``."""
        r3 = np.asarray(R_wc)[..., None, :, 2]
        return r3, np.full(r3.shape[:-1], self.depth_min)

    def binding_rows(self, R_wc: Array) -> LinearRows:
        """The one row that can bind (..., 1, 3): that of the nearest point."""
        r3 = np.asarray(R_wc)[..., :, 2]
        h = row_min(r3 @ self.points_w.T) - self.depth_min
        return LinearRows(r3[..., None, :], h[..., None])


def _depth(request: ConstraintRequest) -> DepthConstraint:
    return DepthConstraint(request.points_w, request.constraints.depth_min_m)


#: The built-in kind ``depth``: ``[constraints] depth_min_m``.
KIND = ConstraintSpec(_depth, "every target point at least depth_min_m in front of the camera")
