"""Small dense QPs on ProxSuite, every answer checked by KKT.

``min_x 1/2 x^T H x + c^T x  s.t.  A x = b,  G x <= h,  lb <= x <= ub`` with ``x`` (n,), for
the arm's joint-space problems (the planner's per-waypoint steps, :mod:`vsplan.planning.joints`,
and the closed loop's differential IK, ``vsplan_sim.rigs.panda``, which builds its QP with mink) and the
online controllers' QPs (:mod:`vsplan.controllers.cbf`, :mod:`vsplan.controllers.vpc`), which
pass the previous period's answer as a warm start (``x0``, ``z0``).

Settings, as for the visibility QP (:mod:`vsplan.qp`, where the measurements are): ProxQP's
defaults stop too early (``eps_abs = 1e-5``) and can report a false ``PRIMAL_INFEASIBLE``; here
``eps_abs = 1e-10``, ``eps_rel = 0``, the duality-gap test on, tight infeasibility tolerances and
the joint box passed as ProxQP's native box constraints. An answer is accepted only when the KKT
conditions hold (relative to the size of the data; an ill-conditioned ``H`` can leave a bound's
multiplier of the wrong sign by 1e-6, so iterations that check their own convergence pass a
looser tolerance). Otherwise an independent test of feasibility follows (the elastic problem
of :func:`least_violation`): :class:`~vsplan.errors.InfeasibleError` when no point meets the
constraints to ``FEASIBILITY_TOL``; else the QP is solved again cold, to the accuracy its
constraints allow and looser (``NEAR_INFEASIBLE_EPS``: double precision cannot meet
``EPS_ABS`` on ill-conditioned data), then preconditioned, each within a bounded iteration
budget, and only then is a :class:`~vsplan.errors.SolverError` reported.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from proxsuite import proxqp

from vsplan.errors import InfeasibleError, SolverError
from vsplan.qp.settings import NO_LOWER, ProxSettings, configure, solved

__all__ = ["DenseQP", "QPData", "kkt_error", "least_violation"]

Array = NDArray[np.float64]

#: Accepted KKT residual, relative to ``1 + |c| + |b| + |h|``.
KKT_REL_TOL = 1e-7
#: A QP whose constraints cannot be met to within this is infeasible.
FEASIBILITY_TOL = 1e-7
#: ProxQP's absolute accuracy (primal and dual residuals, duality gap).
EPS_ABS = 1e-10
#: ProxQP's outer iterations and inner ones per outer iteration, at first and in a retry: the
#: QPs of arm plans, the closed loop's differential IK and ``vpc`` took at most 24 outer and 179
#: inner iterations in all (10,000 QPs of 7-416 variables); the retries that solved took at
#: most 38 and 1125. A QP that runs out the first budget is mostly one that cannot be solved to
#: ``EPS_ABS``: joint-space steps whose Hessian reached 4e7-2e10 after many refinements of one
#: segment (the joints' second difference over a tiny progress), where ProxQP's default budgets
#: (1500 inner per outer) ran 1-250 s.
MAX_ITER, MAX_ITER_IN, RETRY_MAX_ITER, RETRY_MAX_ITER_IN = 50, 200, 60, 100
#: A QP that the first attempt does not solve is solved again to ``NEAR_INFEASIBLE_EPS v``
#: (``v``: how closely its constraints can be met, as the elastic problem of
#: :func:`least_violation` measures it, itself to about 1e-9 where the data is ill-conditioned;
#: at least ``EPS_ABS``), then to 10 and 100 times that (``LOOSER_STEPS``), then preconditioned:
#: asked for more, ProxQP runs out its iterations (joint-space steps of ``random_panda_s6_000``
#: under a 5 % calibration error, 344-384 variables, ``v`` 1.6-3.7e-9, Hessians to 2e10:
#: solved to 1.6e-8 to 2.4e-6 in 0.1-1 s each).
NEAR_INFEASIBLE_EPS, LOOSER_STEPS = 10.0, 3
#: ProxQP's first proximal parameter of the inequalities for a warm start (its default 0.1 is
#: for a cold start: from a guess near the answer, a small one lets the augmented Lagrangian
#: keep the guessed active set; on vpc's QPs of 61 variables and 280 rows, 6 iterations instead
#: of 64 (median), 36 instead of 117 (largest), the same answers; 1e-2 failed some, and the
#: native box with a small one failed, hence only here, where the box is rows).
WARM_MU_IN = 1e-5


@dataclass(frozen=True, eq=False)
class QPData:
    """``H`` (n, n), ``c`` (n,), equalities ``A`` (m, n) ``b`` (m,), inequalities ``G`` (k, n)
    ``h`` (k,) and the box ``lb``, ``ub`` (n,) (``-inf``/``inf`` where unbounded)."""

    H: Array
    c: Array
    A: Array
    b: Array
    G: Array
    h: Array
    lb: Array
    ub: Array

    @classmethod
    def make(cls, H, c, *, A=None, b=None, G=None, h=None, lb=None, ub=None) -> QPData:
        n = len(c)
        empty = np.zeros((0, n))
        return cls(
            np.asarray(H, float), np.asarray(c, float),
            empty if A is None else np.atleast_2d(A), np.zeros(0) if b is None else np.asarray(b, float),
            empty if G is None else np.atleast_2d(G), np.zeros(0) if h is None else np.asarray(h, float),
            np.full(n, -np.inf) if lb is None else np.asarray(lb, float),
            np.full(n, np.inf) if ub is None else np.asarray(ub, float),
        )  # fmt: skip


def kkt_error(qp: QPData, x: Array, y: Array, z: Array, z_box: Array) -> float:
    """The largest KKT residual of ``x`` with multipliers ``y`` (equalities), ``z`` >= 0
    (inequalities) and ``z_box`` (the box: positive at the upper bound, negative at the lower),
    relative to the size of the data."""
    scale = 1.0 + max(np.abs(qp.c).max(initial=0), np.abs(qp.b).max(initial=0), np.abs(qp.h).max(initial=0))
    r_in = qp.G @ x - qp.h
    stationarity = qp.H @ x + qp.c + qp.A.T @ y + qp.G.T @ z + z_box
    lower, upper = x - qp.lb, qp.ub - x
    # complementarity of the box: the multiplier times the gap to its bound, and the multiplier
    # alone where that bound is infinite (it must vanish there; inf * 1e-15 would not)
    gap = np.where(z_box > 0, upper, lower)
    gap_box = np.where(np.isfinite(gap), gap, 1.0) * np.abs(z_box)
    return (
        max(
            np.abs(qp.A @ x - qp.b).max(initial=0.0),
            r_in.max(initial=0.0),
            -lower.min(initial=0.0),
            -upper.min(initial=0.0),
            -z.min(initial=0.0),
            np.abs(stationarity).max(initial=0.0),
            np.abs(z * r_in).max(initial=0.0),
            np.abs(gap_box).max(initial=0.0),
        )
        / scale
    )


class DenseQP:
    """Solves :class:`QPData` problems with ProxSuite (see the module docstring)."""

    def __init__(self) -> None:
        #: The inequality multipliers of the last warm-started answer (the ``z0`` of the next).
        self.z = np.zeros(0)

    def solve(
        self, qp: QPData, tol: float = KKT_REL_TOL, x0: Array | None = None, z0: Array | None = None
    ) -> Array:
        """The optimum ``x`` (n,), its KKT residual at most ``tol`` (relative; ``inf``: ProxQP's
        verdict is enough, for the steps of an iteration that checks its own convergence);
        raises on infeasible or unsolved problems.

        ``x0`` (n,) warm-starts the first attempt (every retry is cold), with ``z0`` the
        :attr:`z` of a previous warm answer to a problem of the same shape. ProxQP 0.8 cannot
        warm-start a problem with its native box (it drops the box multipliers and refuses
        them as a guess), so a warm attempt passes the finite bounds as rows of ``G``."""
        x, status = self._attempt(qp, tol, False, x0, z0)
        if x is not None:
            return x
        violation = least_violation(qp)
        if violation > FEASIBILITY_TOL:
            raise InfeasibleError(
                f"the QP is infeasible (least violation {violation:.3g})",
                waypoint=None,
                groups=(),
            )
        base = max(EPS_ABS, NEAR_INFEASIBLE_EPS * violation)  # ask no more than the data allows
        for eps in base * 10.0 ** np.arange(LOOSER_STEPS):
            if eps > EPS_ABS or x0 is not None:  # (else the first attempt was this one)
                x, status = self._attempt(qp, tol, False, None, None, eps, first=False)
                if x is not None:
                    return x
        x, status = self._attempt(qp, tol, True, None, None, base, first=False)
        if x is None:
            raise SolverError(f"ProxQP returned {status.name} on a feasible QP of {len(qp.c)} variables")
        return x

    def _attempt(
        self,
        qp: QPData,
        tol: float,
        careful: bool,
        x0: Array | None,
        z0: Array | None,
        eps: float = 0.0,
        first: bool = True,
    ) -> tuple[Array | None, proxqp.QPSolverOutput]:
        """One solve of ``qp`` (warm from ``x0`` when given; ``eps``: ProxQP's accuracy, if above
        ``EPS_ABS``; ``first``: with the first attempt's iteration budget): the answer if ProxQP
        solved it and its KKT residual is at most ``tol``, and ProxQP's status."""
        warm = x0 is not None
        problem = _box_as_rows(qp) if warm else qp
        solver = self._solver(problem, careful, warm, eps, first)
        if warm:
            z_guess = z0 if z0 is not None and len(z0) == len(problem.h) else np.zeros(len(problem.h))
            solver.solve(x0, np.zeros(len(qp.b)), z_guess)
        else:
            solver.solve()
        res = solver.results
        if not solved(solver):
            return None, res.info.status
        x = res.x.copy()
        z, z_box = _multipliers(qp, res.z, warm)
        if tol != np.inf and kkt_error(qp, x, res.y, z, z_box) > tol:
            return None, res.info.status
        if warm:
            self.z = res.z.copy()
        return x, res.info.status

    @staticmethod
    def _solver(
        qp: QPData, careful: bool, warm: bool = False, eps: float = 0.0, first: bool = True
    ) -> proxqp.dense.QP:
        """A ProxQP object for ``qp``; ``careful``: preconditioned, with tight infeasibility
        tests; ``warm``: for a warm start, without the native box (``qp`` has none then, see
        :func:`_box_as_rows`); ``eps``: its absolute accuracy (at least ``EPS_ABS``); ``first``:
        the first attempt's iteration budget, else a retry's."""
        n, m, k = len(qp.c), len(qp.b), len(qp.h)
        solver = proxqp.dense.QP(
            n, m, k, not warm, proxqp.dense.HessianType.Dense, proxqp.dense.DenseBackend.PrimalDualLDLT
        )
        budget = (MAX_ITER, MAX_ITER_IN) if first else (RETRY_MAX_ITER, RETRY_MAX_ITER_IN)
        settings = ProxSettings(
            eps_abs=max(eps, EPS_ABS), eps_primal_inf=1e-20 if careful else 1e-14, eps_dual_inf=1e-14,
            duality_gap=True, max_iter=budget[0], max_iter_in=budget[1], refinement=3,
            guess="given" if warm else None, mu_in=WARM_MU_IN,
        )  # fmt: skip
        configure(solver, settings)
        big = 1e20
        box = () if warm else (np.maximum(qp.lb, -big), np.minimum(qp.ub, big))
        solver.init(
            qp.H, qp.c, qp.A if m else None, qp.b if m else None, qp.G if k else None,
            np.full(k, NO_LOWER) if k else None, qp.h if k else None, *box,
            compute_preconditioner=careful,
        )  # fmt: skip
        return solver


def _box_as_rows(qp: QPData) -> QPData:
    """``qp`` with its finite bounds as rows of ``G`` (upper bounds, then lower ones) and no box."""
    n = len(qp.c)
    upper, lower = np.flatnonzero(np.isfinite(qp.ub)), np.flatnonzero(np.isfinite(qp.lb))
    eye = np.eye(n)
    G = np.vstack([qp.G, eye[upper], -eye[lower]])
    h = np.concatenate([qp.h, qp.ub[upper], -qp.lb[lower]])
    free = np.full(n, np.inf)
    return QPData(qp.H, qp.c, qp.A, qp.b, G, h, -free, free)


def _multipliers(qp: QPData, z: Array, folded: bool) -> tuple[Array, Array]:
    """ProxQP's ``z`` as ``qp``'s inequality multipliers (k,) >= 0 and box multipliers (n,)
    (positive at an upper bound), from the native layout or that of :func:`_box_as_rows`."""
    k, n = len(qp.h), len(qp.c)
    z_box = np.zeros(n)
    if not folded:
        return np.maximum(z[:k], 0.0), z[k:]
    upper, lower = np.flatnonzero(np.isfinite(qp.ub)), np.flatnonzero(np.isfinite(qp.lb))
    z_box[upper] += z[k : k + len(upper)]
    z_box[lower] -= z[k + len(upper) :]
    return np.maximum(z[:k], 0.0), z_box


def least_violation(qp: QPData) -> float:
    """The least largest violation of the equalities and inequalities of ``qp`` over its box
    (0 when feasible): the elastic problem ``min 1/2 |s|^2`` with ``A x - s_eq = b``,
    ``G x - s_in <= h``, always feasible, solved by ProxSuite (its own verdict of infeasibility
    can be false, see :mod:`vsplan.qp`)."""
    n, m, k = len(qp.c), len(qp.b), len(qp.h)
    N = n + m + k
    H = np.diag(np.concatenate([np.full(n, 1e-12), np.ones(m + k)]))
    A = np.hstack([qp.A, -np.eye(m), np.zeros((m, k))])
    G = np.hstack([qp.G, np.zeros((k, m)), -np.eye(k)])
    lb = np.concatenate([qp.lb, np.full(m + k, -np.inf)])
    ub = np.concatenate([qp.ub, np.full(m + k, np.inf)])
    elastic = QPData(H, np.zeros(N), A, qp.b, G, qp.h, lb, ub)
    solver = DenseQP._solver(elastic, careful=True, first=False)
    solver.solve()
    x = solver.results.x
    return float(np.abs(x[n:]).max(initial=0.0))
