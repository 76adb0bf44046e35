"""Feature visibility, eq. (13)-(16): every point at least a margin inside each image border.

For a point ``M`` [m] (world) and a camera at ``t`` with rotation ``R_wc``, the camera-frame
point is ``X_c = R_wc^T (M - t)``. A border condition such as ``u >= m0`` reads
``fx X + skew Y + (cx - m0) Z >= 0`` once multiplied by the depth ``Z > 0``, i.e.
``alpha . X_c >= 0`` with ``alpha = [fx, skew, cx - m0]``: a linear row
``(R_wc alpha) . t <= (R_wc alpha) . M`` in ``t``. The four borders give four ``alpha``:

- ``u >= m0``:       ``[ fx,  skew, cx - m0]``
- ``u <= W - m0``:   ``[-fx, -skew, W - m0 - cx]``
- ``v >= n0``:       ``[ 0,   fy,   cy - n0]``
- ``v <= H - n0``:   ``[ 0,  -fy,   H - n0 - cy]``

The multiplication by ``Z`` is exact only for ``Z > 0``; :class:`DepthConstraint` keeps it so.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vsplan.camera import Camera
from vsplan.constraints.base import LinearRows, PointConstraint
from vsplan.constraints.kinds import ConstraintRequest, ConstraintSpec
from vsplan.linalg import row_min, row_norm

__all__ = ["KIND", "VisibilityConstraint"]

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class VisibilityConstraint(PointConstraint):
    """Each of ``points_w`` (N, 3) [m] inside the image with margins ``margin_u``, ``margin_v`` [px].

    The margins are numbers, or arrays of the batch shape of the rotations given to ``rows``
    (one margin per rotation: margins that vary along a path, see
    :meth:`vsplan.planning.problem.PlanningProblem.constraints`). Rows are ordered border-major: border b
    (the order of the module docstring), point k at row ``b * N + k``.
    """

    camera: Camera
    points_w: Array
    margin_u: float | Array
    margin_v: float | Array
    group: str = "visibility"

    def alphas(self) -> Array:
        """The four border vectors ``alpha`` (..., 4, 3) in the camera frame (... the margins' shape)."""
        c = self.camera
        if np.ndim(self.margin_u) == 0 and np.ndim(self.margin_v) == 0:  # one set of borders
            m0, n0 = float(self.margin_u), float(self.margin_v)
            rows = (c.fx, c.skew, c.cx - m0, -c.fx, -c.skew, c.width - m0 - c.cx)
            return np.array((*rows, 0.0, c.fy, c.cy - n0, 0.0, -c.fy, c.height - n0 - c.cy)).reshape(4, 3)
        m0, n0 = np.broadcast_arrays(np.asarray(self.margin_u, float), np.asarray(self.margin_v, float))
        out = np.empty((*m0.shape, 4, 3))
        out[..., :2] = [[c.fx, c.skew], [-c.fx, -c.skew], [0.0, c.fy], [0.0, -c.fy]]
        out[..., 0, 2] = c.cx - m0
        out[..., 1, 2] = c.width - m0 - c.cx
        out[..., 2, 2] = c.cy - n0
        out[..., 3, 2] = c.height - n0 - c.cy
        return out

    #: Rows per point (the four borders); row ``b * N + k`` is border b of point k.
    rows_per_point: ClassVar[int] = 4

    def point_normals(self, R_wc: Array) -> tuple[Array, Array]:
        """The unit normals ``g_b = R_wc alpha_b / |alpha_b|`` (..., 4, 3) and constants ``c_b``
        (..., 4), all zero: border b's row of any point ``M`` is ``g_b . (t - M) + c_b <= 0``."""
        a = self.alphas()
        g = (a / row_norm(a)[..., None]) @ np.swapaxes(R_wc, -1, -2)  # |R a| = |a|
        return g, np.zeros(g.shape[:-1])

    def _normals(self, R_wc: Array) -> tuple[Array, Array]:
        """The unit normals (..., 4, 3) and the offsets of every point (..., 4, N): border b's row
        of point k is ``normal_b . t <= offset_bk``."""
        g, _ = self.point_normals(R_wc)
        offsets = g.reshape(-1, 3) @ self.points_w.T  # one matrix product for the batch
        return g, offsets.reshape(*g.shape[:-1], len(self.points_w))

    def rows(self, R_wc: Array) -> LinearRows:
        g, h = self._normals(R_wc)
        batch, n = g.shape[:-2], len(self.points_w)
        G = np.broadcast_to(g[..., :, None, :], (*batch, 4, n, 3)).reshape(*batch, 4 * n, 3)
        return LinearRows(G, h.reshape(*batch, 4 * n))

    def residual(self, R_wc: Array, t: Array) -> Array:
        """``G t - h`` (..., 4 N) of :meth:`rows`, for positions ``t`` (..., 3) [m]."""
        X_c = (self.points_w - np.asarray(t, dtype=float)[..., None, :]) @ np.asarray(R_wc, dtype=float)
        return self.residual_camera(X_c)

    def residual_camera(self, X_c: Array) -> Array:
        """``G t - h`` (..., 4 n) of points given in the camera frame, ``X_c`` (..., n, 3) [m]
        (:meth:`rows`' points or others, with the margins of the batch shape ...): border b's
        residual is ``-alpha_b . X_c / |alpha_b|``, as a rotation keeps the norm of ``alpha``."""
        c = self.camera
        X, Y, Z = X_c[..., 0], X_c[..., 1], X_c[..., 2]
        m0 = np.asarray(self.margin_u, dtype=float)[..., None]
        n0 = np.asarray(self.margin_v, dtype=float)[..., None]
        a = (c.cx - m0, c.width - m0 - c.cx, c.cy - n0, c.height - n0 - c.cy)  # third components
        fu = np.hypot(c.fx, c.skew)
        u = c.fx * X + c.skew * Y
        r = np.stack(
            [
                -(u + a[0] * Z) / np.hypot(fu, a[0]),
                (u - a[1] * Z) / np.hypot(fu, a[1]),
                -(c.fy * Y + a[2] * Z) / np.hypot(c.fy, a[2]),
                (c.fy * Y - a[3] * Z) / np.hypot(c.fy, a[3]),
            ],
            axis=-2,
        )  # (..., 4, n)
        return r.reshape(*r.shape[:-2], 4 * r.shape[-1])

    def at(self, i: ArrayLike) -> VisibilityConstraint:
        """The constraint at progresses of index ``i`` of the batch its margins were given for."""
        if np.ndim(self.margin_u) == 0 and np.ndim(self.margin_v) == 0:
            return self
        return replace(self, margin_u=np.asarray(self.margin_u)[i], margin_v=np.asarray(self.margin_v)[i])

    def binding_rows(self, R_wc: Array) -> LinearRows:
        """The rows that can bind (..., 4, 3): per border, that of the point nearest to it (all
        rows of one border share the normal ``R_wc alpha_b``, so the least offset binds)."""
        g, h = self._normals(R_wc)
        return LinearRows(g, row_min(h))


def _visibility(request: ConstraintRequest) -> VisibilityConstraint:
    return VisibilityConstraint(request.camera, request.points_w, request.margin_u_px, request.margin_v_px)


#: The built-in kind ``visibility``: eq. (13)-(16) with the margins asked for.
KIND = ConstraintSpec(_visibility, "every target point the margins inside the image, eq. (13)-(16)")
