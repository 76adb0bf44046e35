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
- No preconditioner (``compute_preconditioner=False``): the rows have unit norm already, and
  ProxQP's Ruiz equilibration on top of that gave false ``PRIMAL_INFEASIBLE`` verdicts on small
  feasible sets (0 in 5000 random instances without it).
- The backend is ``PrimalLDLT`` (a 3x3 system). The primal-dual backend was faster with a small
  ``mu_in`` but, warm-started with the default ``mu_in``, returned points 1.2e-5 m off with status
  ``SOLVED``; PrimalLDLT with the settings here had no error above 1e-6 m in 5000 warm-started
  instances. ``mu_in = 1e-4`` is
  passed at every ``init``/``update`` (half the iterations of the default 1e-1) and
  ``nb_iterative_refinement = 3``.
- Warm start: ``initial_guess = WARM_START_WITH_PREVIOUS_RESULT`` is set *before* ``init()``
  (changing it after ``init()`` crashes the next ``solve()``); consecutive waypoints are close,
  so the previous solution is a good guess.
- Every answer is checked against the KKT conditions (primal feasibility, dual sign,
  stationarity, complementarity, all in metres as the rows have unit norm). When an answer
  fails, the problem is first tested for infeasibility independently of ProxQP's verdict
  (:func:`closest_violation`) and :class:`~vsplan.errors.InfeasibleError` raised if so (the
  fast attempt is capped at 1000 iterations so that this test comes soon); a
  feasible problem is solved again cold on a fresh object (default ``mu``, no early
  infeasibility verdict), and :class:`~vsplan.errors.SolverError` raised if that fails too.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass
from functools import cache

import numpy as np
from numpy.typing import ArrayLike, NDArray
from proxsuite import proxqp

from vsplan.constraints.base import LinearRows
from vsplan.errors import InfeasibleError, SolverError
from vsplan.linalg import row_max
from vsplan.qp.dense import QPData, least_violation
from vsplan.qp.settings import NO_LOWER, ProxSettings, configure, solved

__all__ = [
    "KKT_TOL", "VIOLATION_TOL", "Projection", "ProjectionQP", "closest_violation", "kkt_residuals",
    "project_batch",
]  # fmt: skip

Array = NDArray[np.float64]

#: Tolerance [m] of the KKT check on an answer (rows have unit norm).
KKT_TOL = 1e-8
#: A position violates a row when its residual exceeds this [m] (the planners' test).
VIOLATION_TOL = 1e-9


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
    G = rows.G
    r = G @ t - rows.h
    grad = t - t_hat + G.T @ z
    return {
        "primal": max(float(r.max(initial=0.0)), 0.0),
        "dual": max(-float(z.min(initial=0.0)), 0.0),
        "stationarity": math.sqrt(float(grad @ grad)),
        "complementarity": abs(float(z @ r)),
    }


@dataclass(frozen=True)
class _Attempt:
    """One attempt (see the module docstring): ProxQP's settings, and the proximal parameter
    ``mu_in`` given to ``init`` and ``update`` (``None``: ProxQP's default)."""

    settings: ProxSettings
    mu_in: float | None

    @property
    def warm(self) -> bool:
        return self.settings.guess == "previous"


#: The fast attempt (warm start, small mu) and the careful one (cold, default mu, no early
#: infeasibility verdict). The fast one stops after 1000 iterations: feasible instances need 18
#: at the 99th percentile and 574 at most (1500 random instances), while on an infeasible one
#: ProxQP may iterate for tens of seconds (41 s with 10000) before a verdict; the independent
#: infeasibility test then decides in under 1 ms.
_ACCURATE = {"eps_abs": 1e-9, "eps_dual_inf": 1e-14, "duality_gap": True, "refinement": 3}
FAST = _Attempt(ProxSettings(**_ACCURATE, eps_primal_inf=1e-14, max_iter=1_000, guess="previous"), 1e-4)
CAREFUL = _Attempt(ProxSettings(**_ACCURATE, eps_primal_inf=1e-20, max_iter=20_000, guess="none"), None)


def _make_qp(n_in: int, attempt: _Attempt) -> proxqp.dense.QP:
    qp = proxqp.dense.QP(
        3, 0, n_in, False, proxqp.dense.HessianType.Dense, proxqp.dense.DenseBackend.PrimalLDLT
    )
    configure(qp, attempt.settings)
    return qp


class ProjectionQP:
    """Projects positions onto ``G t <= h`` with ProxSuite, warm-starting from the last solve.

    One object serves a sequence of problems with the same number of rows (the waypoints of a
    plan); a change in the number of rows starts a new ProxQP object.
    """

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
            self._qp.update(g=-t_hat, C=G, u=h, mu_in=FAST.mu_in)
        else:
            self._qp = self._init(_make_qp(n_in, FAST), t_hat, G, h, FAST)
        self._qp.solve()
        answer = self._verified(self._qp, t_hat, rows, start, warm=warm, retried=False)
        if answer is not None:
            return answer
        # A verdict of infeasibility is checked independently (ProxQP's can be false); any other
        # failure, or a false verdict, is solved again cold on a fresh object, dropping the warm
        # start (its state may be what went wrong).
        self._qp = None
        if (error := self._infeasible(rows)) is not None:
            raise error
        start = time.perf_counter()
        qp = self._init(_make_qp(n_in, CAREFUL), t_hat, G, h, CAREFUL)
        qp.solve()
        answer = self._verified(qp, t_hat, rows, start, warm=False, retried=True)
        if answer is not None:
            return answer
        raise SolverError(
            f"ProxQP returned {qp.results.info.status.name} after {qp.results.info.iter} "
            f"iterations on a feasible problem ({n_in} rows); KKT residuals "
            f"{kkt_residuals(t_hat, rows, qp.results.x, qp.results.z)}"
        )

    @staticmethod
    def _infeasible(rows: LinearRows) -> InfeasibleError | None:
        violation = closest_violation(rows)
        if violation <= KKT_TOL:
            return None
        return InfeasibleError(
            f"no position satisfies the constraints (least violation {violation:.3g} m)",
            waypoint=None,
            groups=(),
        )

    @staticmethod
    def _init(qp: proxqp.dense.QP, t_hat: Array, G: Array, h: Array, attempt: _Attempt) -> proxqp.dense.QP:
        qp.init(
            np.eye(3), -t_hat, None, None, G, np.full(len(h), NO_LOWER), h,
            compute_preconditioner=False, mu_in=attempt.mu_in,
        )  # fmt: skip
        return qp

    @staticmethod
    def _verified(
        qp: proxqp.dense.QP, t_hat: Array, rows: LinearRows, start: float, *, warm: bool, retried: bool
    ) -> Projection | None:
        """The answer if ProxQP solved and the KKT conditions hold, else ``None``."""
        solve_us = (time.perf_counter() - start) * 1e6
        if not solved(qp):
            return None
        t, z = qp.results.x.copy(), qp.results.z.copy()
        res = kkt_residuals(t_hat, rows, t, z)
        if max(res["primal"], res["dual"], res["stationarity"]) > KKT_TOL or res[
            "complementarity"
        ] > KKT_TOL * max(1.0, float(np.abs(z).sum())):
            return None
        return Projection(t, z, int(qp.results.info.iter), solve_us, warm, retried)


def closest_violation(rows: LinearRows) -> float:
    """``max(G t - h)`` [m] at the point that least violates the rows; > 0 iff infeasible: the
    infeasibility test every QP here shares (:func:`vsplan.qp.dense.least_violation`, the elastic
    problem, always feasible: ProxQP's own verdicts can be false)."""
    G, h = np.asarray(rows.G, dtype=float), np.asarray(rows.h, dtype=float)
    return least_violation(QPData.make(np.zeros((3, 3)), np.zeros(3), G=G, h=h))


@cache
def _subsets(k: int) -> tuple[Array, ...]:
    """Index arrays of every set of 1, 2 and 3 of ``k`` rows, one array (C, size) per size."""
    return tuple(
        np.array(list(itertools.combinations(range(k), size)), dtype=int).reshape(-1, size)
        for size in (1, 2, 3)
        if size <= k
    )


def _on_subsets(G: Array, h: Array, t_hat: Array, S: Array) -> tuple[Array, Array, NDArray[np.bool_]]:
    """For every set ``S`` (C, s) of s = 1, 2 or 3 unit rows: the projection of ``t_hat`` (M, 3)
    onto the affine hull of the rows (M, C, 3), its multipliers (M, C, s), and whether the rows
    are independent (M, C); closed forms (normal equations with the Gram matrix, or Cramer)."""
    A, b = G[:, S], h[:, S]  # (M, C, s, 3), (M, C, s)
    r = np.einsum("mcsj,mj->mcs", A, t_hat) - b  # residual of t_hat on each row
    if S.shape[1] == 1:
        lam = r
        return t_hat[:, None] - lam * A[:, :, 0], lam, np.ones(lam.shape[:2], dtype=bool)
    if S.shape[1] == 2:
        g = np.einsum("mcj,mcj->mc", A[:, :, 0], A[:, :, 1])
        det = 1.0 - g * g
        ok = det > 1e-12
        det = np.where(ok, det, 1.0)
        lam = np.stack([r[..., 0] - g * r[..., 1], r[..., 1] - g * r[..., 0]], axis=-1) / det[..., None]
        return t_hat[:, None] - np.einsum("mcs,mcsj->mcj", lam, A), lam, ok
    a1, a2, a3 = A[:, :, 0], A[:, :, 1], A[:, :, 2]
    c = np.stack([np.cross(a2, a3), np.cross(a3, a1), np.cross(a1, a2)], axis=-2)  # rows of det A^-T
    det = np.einsum("mcj,mcj->mc", a1, c[:, :, 0])
    ok = np.abs(det) > 1e-9
    det = np.where(ok, det, 1.0)
    x = np.einsum("mcs,mcsj->mcj", b, c) / det[..., None]  # the point where the 3 planes meet
    lam = np.einsum("mcsj,mcj->mcs", c, t_hat[:, None] - x) / det[..., None]
    return x, lam, ok


def project_batch(t_hat: ArrayLike, rows: LinearRows, tol: float = 1e-10) -> tuple[Array, NDArray[np.bool_]]:
    """Exact projections of many positions ``t_hat`` (M, 3) [m] onto their unit rows (M, k, 3),
    and which of them are verified (M,).

    In 3 variables the projection lies on a face spanned by at most 3 linearly independent
    active rows, so it is the projection of ``t_hat`` onto the affine hull of one set of 1, 2 or
    3 rows (or ``t_hat`` itself), computed in closed form. A candidate that is feasible (to
    ``tol``) with multipliers >= 0 (to ``KKT_TOL``) satisfies the KKT conditions (stationarity
    and complementarity hold by construction), so it *is* the projection (the problem is
    strictly convex): the sets are tried by size, 1 then 2 then 3, each size only for the
    positions not yet verified (most waypoints have one active row). A waypoint that is
    infeasible, or with no verified candidate, is left unverified, for :class:`ProjectionQP`
    (ProxSuite) to solve or to prove infeasible. ``rows`` should be the binding rows (5, plus 6
    for a box), as the number of candidates grows as ``k^3``.
    """
    t_hat = np.asarray(t_hat, dtype=float)
    G, h = np.asarray(rows.G, dtype=float), np.asarray(rows.h, dtype=float)
    best = t_hat.copy()
    verified = row_max(np.einsum("mkj,mj->mk", G, t_hat) - h, initial=-np.inf) <= tol
    for S in _subsets(h.shape[1]):
        todo = np.flatnonzero(~verified)
        if len(todo) == 0:
            break
        G_t, h_t = G[todo], h[todo]
        cand, lam, ok = _on_subsets(G_t, h_t, t_hat[todo], S)
        good = ok & (lam.min(axis=-1) >= -KKT_TOL)
        good &= ((cand @ np.swapaxes(G_t, 1, 2)) - h_t[:, None, :] <= tol).all(axis=-1)
        hit = good.any(axis=1)
        c = np.argmax(good, axis=1)[hit]
        best[todo[hit]] = cand[np.flatnonzero(hit), c]
        verified[todo[hit]] = True
    return best, verified
