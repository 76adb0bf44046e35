"""Small dense solves at LAPACK's own cost, and reductions over short last axes.

numpy's ``linalg.solve`` and ``linalg.lstsq`` spend 4 and 12 us per call on a 6 x 6 system or
an 8 x 6 least-squares problem, most of it in the wrapper (type checks, work-space queries):
the control step's pose refinement and IBVS law call them every period. These call the same
LAPACK routines (``gesv``, ``gelsd``) through SciPy's bindings, 0.8 and 6.4 us (measured in one
run on this project's machine), with the same answers (``tests/test_linalg.py``).

numpy reduces along a short last axis (4 to 64 points, the 11 rows of a waypoint) one row
at a time: the largest of each row of a (253, 16) array takes 15 us, of a (3027, 4) array
106 us. :func:`row_max` and :func:`row_min` reduce a transposed copy along its first axis
instead, where the rows are combined element by element (6 and 10 us), with the same values;
:func:`row_norm` sums the squares of the components one component at a time (the norms of
(252, 16, 3) vectors: 60 -> 14 us), in the order ``numpy.linalg.norm`` sums them (the same bits).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import lapack

__all__ = ["interp_columns", "lstsq", "row_max", "row_min", "row_norm", "solve"]

Array = NDArray[np.float64]


def solve(A: Array, b: Array) -> Array:
    """``x`` with ``A x = b`` for a square ``A`` (n, n) and ``b`` (n,) or (n, k), by LU with
    partial pivoting (``gesv``, as ``numpy.linalg.solve``); raises ``numpy.linalg.LinAlgError``
    when ``A`` is singular."""
    _, _, x, info = lapack.dgesv(A, b)
    if info != 0:
        raise np.linalg.LinAlgError(f"singular matrix (LAPACK dgesv info {info})")
    return x


def lstsq(A: Array, b: Array) -> Array:
    """The least-norm least-squares solution ``x = A+ b`` for ``A`` (m, n), ``b`` (m,): by SVD
    (``gelsd``), singular values below ``eps max(m, n)`` times the largest dropped, as
    ``numpy.linalg.lstsq(A, b, rcond=None)``."""
    m, n = A.shape
    lwork, iwork = _gelsd_work(m, n)
    rhs = b if m >= n else np.concatenate([b, np.zeros(n - m)])
    x, _, _, info = lapack.dgelsd(A, rhs, lwork, iwork, cond=np.finfo(float).eps * max(m, n))
    if info != 0:
        raise np.linalg.LinAlgError(f"SVD did not converge (LAPACK dgelsd info {info})")
    return x[:n]


@lru_cache(maxsize=64)
def _gelsd_work(m: int, n: int) -> tuple[int, int]:
    """``gelsd``'s work-space sizes for an (m, n) problem with one right-hand side."""
    lwork, iwork, info = lapack.dgelsd_lwork(m, n, 1, -1)
    if info != 0:
        raise np.linalg.LinAlgError(f"LAPACK dgelsd_lwork info {info}")
    return int(lwork), int(iwork)


def row_max(x: Array, initial: float | None = None) -> Array:
    """``x.max(axis=-1)`` (...) of ``x`` (..., n), faster for short rows (see the module
    docstring); ``initial`` as numpy's (needed where ``n`` may be 0)."""
    return _first_axis_first(x).max(axis=0, **_initial(initial))


def row_min(x: Array, initial: float | None = None) -> Array:
    """``x.min(axis=-1)`` (...) of ``x`` (..., n), faster for short rows (see :func:`row_max`)."""
    return _first_axis_first(x).min(axis=0, **_initial(initial))


def row_norm(x: Array) -> Array:
    """The Euclidean norms (...) of the vectors ``x`` (..., n) (``numpy.linalg.norm(x, axis=-1)``)
    for short vectors, as in the module docstring; bit for bit numpy's up to ``n = 7`` (numpy
    sums longer rows pairwise)."""
    s = x[..., 0] * x[..., 0]
    for i in range(1, x.shape[-1]):
        s += x[..., i] * x[..., i]
    return np.sqrt(s)


def _first_axis_first(x: Array) -> Array:
    """The last axis of ``x`` moved first, as a contiguous copy."""
    return np.ascontiguousarray(np.moveaxis(x, -1, 0))


def _initial(initial: float | None) -> dict[str, float]:
    return {} if initial is None else {"initial": initial}


def interp_columns(x: ArrayLike, xp: Array, fp: Array) -> Array:
    """The piecewise-linear function through ``fp`` (K, m) at the increasing knots ``xp`` (K,),
    at ``x`` (...): (..., m), constant beyond the ends (``numpy.interp`` per column)."""
    return np.stack([np.interp(x, xp, fp[:, k]) for k in range(fp.shape[1])], axis=-1)
