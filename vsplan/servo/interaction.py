"""The interaction matrix of point features (see :mod:`vsplan.servo` for the conventions)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vsplan.errors import check_choice

__all__ = ["interaction_matrix", "point_interaction"]

Array = NDArray[np.float64]


def point_interaction(xy: ArrayLike, Z: ArrayLike) -> Array:
    """``L`` (..., 2N, 6) of points at normalized coordinates ``xy`` (..., N, 2) and depths ``Z``
    (..., N) [m].

    For one point: ``[[-1/Z, 0, x/Z, x y, -(1 + x^2), y], [0, -1/Z, y/Z, 1 + y^2, -x y, -x]]``.
    """
    xy = np.asarray(xy, dtype=float)
    x, y = xy[..., 0], xy[..., 1]
    iz = 1.0 / np.asarray(Z, dtype=float)
    zero = np.zeros_like(x)
    Lx = np.stack([-iz, zero, x * iz, x * y, -(1.0 + x * x), y], axis=-1)
    Ly = np.stack([zero, -iz, y * iz, 1.0 + y * y, -x * y, -x], axis=-1)
    return np.stack([Lx, Ly], axis=-2).reshape(*x.shape[:-1], -1, 6)


def interaction_matrix(kind: str, xy: Array, Z: Array, xy_star: Array, Z_star: Array) -> Array:
    """``L`` at the ``current`` features, at the ``desired`` ones, or the ``mean`` of both."""
    if kind == "current":
        return point_interaction(xy, Z)
    if kind == "desired":
        return point_interaction(xy_star, Z_star)
    check_choice("servo.interaction", kind, ("current", "desired", "mean"))
    return 0.5 * (point_interaction(xy, Z) + point_interaction(xy_star, Z_star))
