"""The constraint interface: linear rows ``G t <= h`` in the camera position for a fixed rotation.

``t`` is the camera centre in the world [m] (the translation of ``T_wc``); the rotation
``R_wc`` is held fixed, as in the paper's eq. (12)-(16). Every constraint is a
:class:`Constraint` (mink's ``Limit`` is the model): a ``group`` name and one method to write,
``rows(R_wc)``, that returns its rows for a rotation (or a batch of rotations of shape
(..., 3, 3)). Rows are scaled to unit norm, so ``G t - h`` is the signed distance [m] of ``t``
to each half-space (positive when violated).

A new kind of constraint (joint limits, obstacles, ...) plugs into the planner by subclassing
:class:`Constraint`. It may override ``residual(R_wc, t)``, its rows' ``G t - h`` without
building ``G`` (for the many samples of the planner's dense check), ``binding_rows(R_wc)``: the
subset of its rows that can bind, with the same feasible set (for a fixed rotation all
visibility rows of one border share one normal, so only the tightest point per border matters,
and of the depth rows only the nearest point's; the QP then has 5 rows instead of 5 N, whatever
the number of points), and ``at(i)``: a constraint built for a batch of progresses (margins
that vary along the path) at those of index ``i``. A :class:`PointConstraint` has
``rows_per_point`` rows per target point (visibility, depth) and gives, for the dense check,
``residual_camera(X_c)`` (the residuals of points given in the camera frame, row b of point k at
``b n + k``) and ``point_normals(R_wc)``: unit normals ``g`` (..., q, 3) and constants ``c``
(..., q) such that row b of any point ``M`` is ``g_b . (t - M) + c_b <= 0``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["Constraint", "LinearRows", "PointConstraint", "normalized_rows", "stack_residuals", "stack_rows"]

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class LinearRows:
    """Rows ``G t <= h``: ``G`` of shape (..., k, 3), ``h`` of shape (..., k)."""

    G: Array
    h: Array

    def residual(self, t: ArrayLike) -> Array:
        """``G t - h`` (..., k) [m] for positions ``t`` of shape (..., 3)."""
        return (self.G @ np.asarray(t, dtype=float)[..., None])[..., 0] - self.h


class Constraint(ABC):
    """A set of linear rows in the camera position for a fixed camera rotation (subclasses are
    frozen dataclasses with a ``group`` field: the name the plan's rows are declared under)."""

    group: str
    #: Rows that do not depend on the rotation (the workspace box): linear along a straight segment.
    rotation_free: ClassVar[bool] = False

    @abstractmethod
    def rows(self, R_wc: Array) -> LinearRows:
        """Rows for a rotation ``R_wc`` (3, 3), or a batch (..., 3, 3)."""

    def residual(self, R_wc: Array, t: ArrayLike) -> Array:
        """``G t - h`` (..., k) [m] of :meth:`rows` for positions ``t`` (..., 3) [m]."""
        return self.rows(R_wc).residual(t)

    def binding_rows(self, R_wc: Array) -> LinearRows:
        """The rows that can bind, with the same feasible set as :meth:`rows` (default: all)."""
        return self.rows(R_wc)

    def at(self, i: ArrayLike) -> Constraint:
        """This constraint, built for a batch of progresses, at those of index ``i`` (default:
        itself, for a constraint that does not vary along the path)."""
        return self


class PointConstraint(Constraint):
    """A constraint of ``rows_per_point`` rows per point of ``points_w`` (N, 3) [m]."""

    #: Rows per point; row ``b * N + k`` is row b of point k.
    rows_per_point: ClassVar[int]
    points_w: Array

    @abstractmethod
    def residual_camera(self, X_c: Array) -> Array:
        """``G t - h`` (..., q n) of points given in the camera frame, ``X_c`` (..., n, 3) [m]."""

    @abstractmethod
    def point_normals(self, R_wc: Array) -> tuple[Array, Array]:
        """Unit normals ``g`` (..., q, 3) and constants ``c`` (..., q): row b of any point ``M``
        is ``g_b . (t - M) + c_b <= 0``."""


def normalized_rows(G: Array, h: Array) -> LinearRows:
    """Scale each row of ``G t <= h`` to unit norm (rows of zero norm are kept as they are)."""
    n = np.linalg.norm(G, axis=-1)
    n = np.where(n > 0.0, n, 1.0)
    return LinearRows(G / n[..., None], h / n)


def stack_rows(constraints: Sequence[Constraint], R_wc: Array, *, binding: bool = False) -> LinearRows:
    """All rows of ``constraints`` for ``R_wc`` (3, 3) or (..., 3, 3), in order; with ``binding``,
    only those that can bind (:meth:`Constraint.binding_rows`): the same feasible set."""
    parts = [c.binding_rows(R_wc) if binding else c.rows(R_wc) for c in constraints]
    batch = np.shape(R_wc)[:-2]
    G = np.concatenate([np.broadcast_to(p.G, (*batch, *p.G.shape[-2:])) for p in parts], axis=-2)
    h = np.concatenate([np.broadcast_to(p.h, (*batch, p.h.shape[-1])) for p in parts], axis=-1)
    return LinearRows(G, h)


def stack_residuals(constraints: Sequence[Constraint], R_wc: Array, t: ArrayLike) -> Array:
    """``G t - h`` (..., m) of all rows of ``constraints`` for rotations ``R_wc`` (..., 3, 3) and
    positions ``t`` (..., 3), in the order of :func:`stack_rows`."""
    t = np.asarray(t, dtype=float)
    batch = np.broadcast_shapes(np.shape(R_wc)[:-2], t.shape[:-1])
    parts = [c.residual(R_wc, t) for c in constraints]
    return np.concatenate([np.broadcast_to(p, (*batch, p.shape[-1])) for p in parts], axis=-1)
