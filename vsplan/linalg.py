"""Small dense solves at LAPACK's own cost.

numpy's ``linalg.solve`` and ``linalg.lstsq`` spend 4 and 12 us per call on a 6 x 6 system or
an 8 x 6 least-squares problem, most of it in the wrapper (type checks, work-space queries):
the control step's pose refinement and IBVS law call them every period. These call the same
LAPACK routines (``gesv``, ``gelsd``) through SciPy's bindings, 0.8 and 6.4 us (measured in one
run on this project's machine), with the same answers (``tests/test_linalg.py``).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import lapack

__all__ = ["lstsq", "solve"]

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
