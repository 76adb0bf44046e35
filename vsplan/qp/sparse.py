"""Sparse QPs on ProxSuite: ``min 1/2 x^T H x + g^T x  s.t.  C x <= u`` with sparse ``H`` (n, n)
and ``C`` (k, n), for the whole-path plan (:mod:`vsplan.planning.path_qp`), with the settings of
:mod:`vsplan.qp.settings`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from proxsuite import proxqp

from vsplan.qp.settings import NO_LOWER, ProxSettings, configure, solved

__all__ = ["SparseAnswer", "solve_sparse"]

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class SparseAnswer:
    """ProxQP's answer: ``x`` (n,), whether it ``solved`` (status ``SOLVED`` and a finite
    ``x``), and the status's name."""

    x: Array
    solved: bool
    status: str


def solve_sparse(
    H: sp.spmatrix,
    g: Array,
    C: sp.spmatrix,
    u: Array,
    settings: ProxSettings,
    start: tuple[Array, Array] | None = None,
) -> SparseAnswer:
    """The QP above by ProxSuite's sparse ProxQP, from ``start`` (an ``x`` (n,) and the rows'
    multipliers ``z`` (k,), with ``settings.guess = "given"``) when given."""
    C = sp.csc_matrix(C)
    n, k = H.shape[0], C.shape[0]
    qp = proxqp.sparse.QP(n, 0, k)
    configure(qp, settings)
    qp.init(H, g, None, None, C, np.full(k, NO_LOWER), u)
    if start is not None:
        qp.solve(start[0], np.zeros(0), start[1])
    else:
        qp.solve()
    return SparseAnswer(np.asarray(qp.results.x), solved(qp), qp.results.info.status.name)
