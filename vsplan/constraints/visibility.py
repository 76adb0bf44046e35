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

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vsplan.camera import Camera
from vsplan.constraints.base import LinearRows

__all__ = ["VisibilityConstraint"]

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class VisibilityConstraint:
    """Each of ``points_w`` (N, 3) [m] inside the image with margins ``margin_u``, ``margin_v`` [px].

    The margins are numbers, or arrays of the batch shape of the rotations given to ``rows``
    (one margin per rotation: margins that vary along a path, see
    :meth:`vsplan.problem.PlanningProblem.constraints`). Rows are ordered border-major: border b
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
        m0, n0 = np.broadcast_arrays(np.asarray(self.margin_u, float), np.asarray(self.margin_v, float))
        one, zero = np.ones_like(m0), np.zeros_like(m0)
        borders = (
            (c.fx * one, c.skew * one, c.cx - m0),
            (-c.fx * one, -c.skew * one, c.width - m0 - c.cx),
            (zero, c.fy * one, c.cy - n0),
            (zero, -c.fy * one, c.height - n0 - c.cy),
        )
        return np.stack([np.stack(b, axis=-1) for b in borders], axis=-2)

    def _normals(self, R_wc: Array) -> tuple[Array, Array]:
        """The unit normals ``R_wc alpha_b / |alpha_b|`` (..., 4, 3) and the offsets of every point
        (..., 4, N): border b's row of point k is ``normal_b . t <= offset_bk``."""
        g = self.alphas() @ np.swapaxes(R_wc, -1, -2)
        g = g / np.linalg.norm(g, axis=-1, keepdims=True)
        return g, g @ self.points_w.T

    def rows(self, R_wc: Array) -> LinearRows:
        g, h = self._normals(R_wc)
        batch, n = g.shape[:-2], len(self.points_w)
        G = np.broadcast_to(g[..., :, None, :], (*batch, 4, n, 3)).reshape(*batch, 4 * n, 3)
        return LinearRows(G, h.reshape(*batch, 4 * n))

    def residual(self, R_wc: Array, t: Array) -> Array:
        """``G t - h`` (..., 4 N) of :meth:`rows`, for positions ``t`` (..., 3) [m]."""
        g, h = self._normals(R_wc)
        r = (g @ np.asarray(t, dtype=float)[..., None]) - h  # (..., 4, N)
        return r.reshape(*r.shape[:-2], -1)

    def binding_rows(self, R_wc: Array) -> LinearRows:
        """The rows that can bind (..., 4, 3): per border, that of the point nearest to it (all
        rows of one border share the normal ``R_wc alpha_b``, so the least offset binds)."""
        g, h = self._normals(R_wc)
        return LinearRows(g, h.min(axis=-1))
