"""The visibility QP of eq. (12): the Euclidean projection of a camera position onto ``G t <= h``.

``min_t ||t - t_hat||^2  s.t.  G t <= h`` with ``t`` (3,) [m], solved with ProxSuite's dense
ProxQP as ``min 1/2 t^T t - t_hat^T t`` with only upper bounds on ``C t = G t``.

Settings, and why (measured with proxsuite 0.8.0 against an exact active-set enumeration, see
``tests/test_qp.py`` and ``scripts/bench_qp.py``):

- ProxQP's defaults (``eps_abs = 1e-5``, ``eps_rel = 0``) stop far from the solution (errors
  above 1e-6 m on most instances) and report false ``PRIMAL_INFEASIBLE`` on about 1-2 % of
  feasible instances. We use ``eps_abs = 1e-9``, ``eps_rel = 0``, ``eps_primal_inf =
  eps_dual_inf = 1e-14`` and the duality-gap test (``check_duality_gap``,
  ``eps_duality_gap_abs = 1e-9``): without the gap test, warm-started solves return points
  up to 3e-5 m off with status ``SOLVED``. ``proxqp.dense.solve()`` cannot set the duality-gap
  or infeasibility tolerances, so a ``proxqp.dense.QP`` object is kept and reused.
- The backend is ``PrimalLDLT`` (a 3x3 system; the primal-dual one is no faster here and was
  less accurate), ``mu_in = 1e-4`` passed at every ``init``/``update`` (half the iterations
  of the default 1e-1) and ``nb_iterative_refinement = 3``.
- Warm start: ``initial_guess = WARM_START_WITH_PREVIOUS_RESULT`` is set *before* ``init()``
  (changing it after ``init()`` crashes the next ``solve()``); consecutive waypoints are close,
  so the previous solution is a good guess.
- Every answer is checked against the KKT conditions (primal feasibility, dual sign,
  stationarity, complementarity, all in metres as the rows have unit norm). An answer that fails
  is solved again cold on a fresh object with more iterations; if that fails too, the problem is
  tested for infeasibility (``primal_infeasibility_solving``: the closest primal-feasible point)
  and :class:`~vsplan.errors.InfeasibleError` or :class:`~vsplan.errors.SolverError` is raised.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from proxsuite import proxqp

from vsplan.constraints.base import LinearRows
from vsplan.errors import InfeasibleError, SolverError

__all__ = ["KKT_TOL", "Projection", "ProjectionQP", "kkt_residuals"]

Array = NDArray[np.float64]

#: Tolerance [m] of the KKT check on an answer (rows have unit norm).
KKT_TOL = 1e-8
_NO_LOWER = -1e20
_SOLVED = proxqp.QPSolverOutput.PROXQP_SOLVED
_CLOSEST = proxqp.QPSolverOutput.PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE


@dataclass(frozen=True, eq=False)
class Projection:
    """A verified solution: position ``t`` (3,) [m], multipliers ``z`` (k,) >= 0, solver figures."""

    t: Array
    z: Array
    iterations: int
    solve_us: float
    warm: bool
    retried: bool


def kkt_residuals(t_hat: Array, rows: LinearRows, t: Array, z: Array) -> dict[str, float]:
    """The four KKT residuals [m] of ``t`` with multipliers ``z`` for ``min ||t - t_hat||^2``."""
    r = rows.residual(t)
    return {
        "primal": float(max(r.max(initial=0.0), 0.0)),
        "dual": float(max(-z.min(initial=0.0), 0.0)),
        "stationarity": float(np.linalg.norm(t - t_hat + rows.G.T @ z)),
        "complementarity": float(np.abs(z @ r)),
    }


def _make_qp(n_in: int, *, warm: bool, max_iter: int) -> proxqp.dense.QP:
    qp = proxqp.dense.QP(
        3, 0, n_in, False, proxqp.dense.HessianType.Dense, proxqp.dense.DenseBackend.PrimalLDLT
    )
    s = qp.settings
    s.eps_abs, s.eps_rel = 1e-9, 0.0
    s.eps_primal_inf = s.eps_dual_inf = 1e-14
    s.check_duality_gap = True
    s.eps_duality_gap_abs, s.eps_duality_gap_rel = 1e-9, 0.0
    s.nb_iterative_refinement = 3
    s.max_iter = max_iter
    s.initial_guess = (
        proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT if warm else proxqp.InitialGuess.NO_INITIAL_GUESS
    )
    return qp


class ProjectionQP:
    """Projects positions onto ``G t <= h`` with ProxSuite, warm-starting from the last solve.

    One object serves a sequence of problems with the same number of rows (the waypoints of a
    plan); a change in the number of rows starts a new ProxQP object.
    """

    MU_IN = 1e-4

    def __init__(self) -> None:
        self._qp: proxqp.dense.QP | None = None

    def reset(self) -> None:
        """Forget the warm start."""
        self._qp = None

    def solve(self, t_hat: ArrayLike, rows: LinearRows) -> Projection:
        """The projection of ``t_hat`` (3,) [m] onto ``rows``; raises on infeasible problems."""
        t_hat = np.asarray(t_hat, dtype=float)
        G, h = np.ascontiguousarray(rows.G, dtype=float), np.ascontiguousarray(rows.h, dtype=float)
        n_in = len(h)
        warm = self._qp is not None and self._qp.model.n_in == n_in
        start = time.perf_counter()
        if warm:
            self._qp.update(g=-t_hat, C=G, u=h, mu_in=self.MU_IN)
        else:
            self._qp = _make_qp(n_in, warm=True, max_iter=10_000)
            self._qp.init(np.eye(3), -t_hat, None, None, G, np.full(n_in, _NO_LOWER), h, mu_in=self.MU_IN)
        self._qp.solve()
        solve_us = (time.perf_counter() - start) * 1e6
        answer = self._verified(self._qp, t_hat, rows, solve_us, warm=warm, retried=False)
        if answer is not None:
            return answer
        # A wrong or failed answer: solve cold on a fresh object, with the default mu and more
        # iterations, and drop the warm start (its state may be what went wrong).
        self._qp = None
        start = time.perf_counter()
        qp = _make_qp(n_in, warm=False, max_iter=200_000)
        qp.init(np.eye(3), -t_hat, None, None, G, np.full(n_in, _NO_LOWER), h)
        qp.solve()
        solve_us = (time.perf_counter() - start) * 1e6
        answer = self._verified(qp, t_hat, rows, solve_us, warm=False, retried=True)
        if answer is not None:
            return answer
        violation = closest_violation(rows)
        if violation > KKT_TOL:
            raise InfeasibleError(
                f"no position satisfies the constraints (least violation {violation:.3g} m)",
                waypoint=None,
                groups=(),
            )
        raise SolverError(
            f"ProxQP returned {qp.results.info.status.name} after {qp.results.info.iter} "
            f"iterations on a feasible problem ({n_in} rows); KKT residuals "
            f"{kkt_residuals(t_hat, rows, qp.results.x, qp.results.z)}"
        )

    @staticmethod
    def _verified(
        qp: proxqp.dense.QP,
        t_hat: Array,
        rows: LinearRows,
        solve_us: float,
        *,
        warm: bool,
        retried: bool,
    ) -> Projection | None:
        if qp.results.info.status != _SOLVED:
            return None
        t, z = qp.results.x.copy(), qp.results.z.copy()
        res = kkt_residuals(t_hat, rows, t, z)
        if (
            max(res["primal"], res["dual"], res["stationarity"]) > KKT_TOL
            or res["complementarity"] > 0.1 * KKT_TOL
        ):
            return None
        return Projection(t, z, int(qp.results.info.iter), solve_us, warm, retried)


def closest_violation(rows: LinearRows) -> float:
    """Least achievable ``max(G t - h)`` [m], > 0 when ``G t <= h`` has no solution.

    Solved as a small LP, ``min s  s.t.  G t - s <= h``, with ProxQP (a tiny regularization
    keeps it a strictly convex QP; the bound ``s >= -1`` keeps it bounded).
    """
    G, h = np.asarray(rows.G, float), np.asarray(rows.h, float)
    n_in = len(h)
    C = np.vstack([np.hstack([G, -np.ones((n_in, 1))]), [[0.0, 0.0, 0.0, -1.0]]])
    u = np.concatenate([h, [1.0]])
    qp = proxqp.dense.QP(4, 0, n_in + 1)
    qp.settings.eps_abs, qp.settings.eps_rel = 1e-10, 0.0
    qp.settings.max_iter = 200_000
    qp.init(
        1e-9 * np.eye(4),
        np.array([0.0, 0.0, 0.0, 1.0]),
        None,
        None,
        C,
        np.full(n_in + 1, _NO_LOWER),
        u,
    )
    qp.solve()
    t = qp.results.x[:3]
    return float(rows.residual(t).max())
