"""The constraint interface: linear rows ``G t <= h`` in the camera position for a fixed rotation.

``t`` is the camera centre in the world [m] (the translation of ``T_wc``); the rotation
``R_wc`` is held fixed, as in the paper's eq. (12)-(16). Every constraint is an object with a
``group`` name and one method, ``rows(R_wc)``, that returns its rows for a rotation (or a batch
of rotations of shape (..., 3, 3)). Rows are scaled to unit norm, so ``G t - h`` is the signed
distance [m] of ``t`` to each half-space (positive when violated).

A new kind of constraint (joint limits, obstacles, ...) plugs into the planner by implementing
this protocol. A constraint may also offer ``residual(R_wc, t)``, its rows' ``G t - h`` without
building ``G`` (for the many samples of the planner's dense check), and ``binding_rows(R_wc)``:
the subset of its rows that can bind, with the same feasible set (for a fixed rotation all
visibility rows of one border share one normal, so only the tightest point per border matters,
and of the depth rows only the nearest point's); the QP then has 5 rows instead of 5 N,
whatever the number of points. A constraint with ``rows_per_point`` rows per target point
(visibility, depth) offers, for the dense check, ``residual_camera(X_c)`` (the residuals of
points given in the camera frame, row b of point k at ``b n + k``) and ``point_normals(R_wc)``:
unit normals ``g`` (..., q, 3) and constants ``c`` (..., q) such that row b of any point ``M``
is ``g_b . (t - M) + c_b <= 0``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["Constraint", "LinearRows", "normalized_rows", "stack_residuals", "stack_rows"]

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class LinearRows:
    """Rows ``G t <= h``: ``G`` of shape (..., k, 3), ``h`` of shape (..., k)."""

    G: Array
    h: Array

    def residual(self, t: ArrayLike) -> Array:
        """``G t - h`` (..., k) [m] for positions ``t`` of shape (..., 3)."""
        return (self.G @ np.asarray(t, dtype=float)[..., None])[..., 0] - self.h


@runtime_checkable
class Constraint(Protocol):
    """A set of linear rows in the camera position for a fixed camera rotation."""

    group: str

    def rows(self, R_wc: Array) -> LinearRows:
        """Rows for a rotation ``R_wc`` (3, 3), or a batch (..., 3, 3)."""
        ...


def normalized_rows(G: Array, h: Array) -> LinearRows:
    """Scale each row of ``G t <= h`` to unit norm (rows of zero norm are kept as they are)."""
    n = np.linalg.norm(G, axis=-1)
    n = np.where(n > 0.0, n, 1.0)
    return LinearRows(G / n[..., None], h / n)


def stack_rows(constraints: Sequence[Constraint], R_wc: Array, *, binding: bool = False) -> LinearRows:
    """All rows of ``constraints`` for ``R_wc`` (3, 3) or (..., 3, 3), in order; with ``binding``,
    only those that can bind (``binding_rows`` where a constraint has it): the same feasible set."""
    parts = [getattr(c, "binding_rows", c.rows)(R_wc) if binding else c.rows(R_wc) for c in constraints]
    batch = np.shape(R_wc)[:-2]
    G = np.concatenate([np.broadcast_to(p.G, (*batch, *p.G.shape[-2:])) for p in parts], axis=-2)
    h = np.concatenate([np.broadcast_to(p.h, (*batch, p.h.shape[-1])) for p in parts], axis=-1)
    return LinearRows(G, h)


def stack_residuals(constraints: Sequence[Constraint], R_wc: Array, t: ArrayLike) -> Array:
    """``G t - h`` (..., m) of all rows of ``constraints`` for rotations ``R_wc`` (..., 3, 3) and
    positions ``t`` (..., 3), in the order of :func:`stack_rows` (a constraint's ``residual``
    where it has one)."""
    t = np.asarray(t, dtype=float)
    batch = np.broadcast_shapes(np.shape(R_wc)[:-2], t.shape[:-1])
    parts = [c.residual(R_wc, t) if hasattr(c, "residual") else c.rows(R_wc).residual(t) for c in constraints]
    return np.concatenate([np.broadcast_to(p, (*batch, p.shape[-1])) for p in parts], axis=-1)
