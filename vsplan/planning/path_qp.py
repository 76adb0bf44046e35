"""The whole-path plan (``[planner] method = "path"``): all waypoint positions in one sparse QP.

The paper projects each waypoint on its own (:mod:`vsplan.planning.planner`), so the planned path has
corners where the active constraints change. Here the interior waypoint centres ``t_i`` (the two
ends are the given poses) are chosen together, for the waypoints' rotations of the straight
path, minimizing

    sum_i w_i |t_i - t_hat_i|^2  +  l^4 sum_i w_i |t''_i|^2

with ``t_hat_i`` the straight path, ``t''_i`` the second derivative of the centre in the progress
``sigma`` (finite differences on the waypoints' ``sigma``, unequal spacing allowed), ``w_i`` the
progress each waypoint stands for (so the sums approximate integrals over ``sigma`` and do not
depend on the step), and ``l`` the smoothing length (``[planner] smoothing``, in units of
progress: a detour spreads over about ``l`` of the path instead of ending in a corner). Subject
to every waypoint's binding rows (visibility with the planning margin, depth, workspace: the
same rows as the paper's projection). The dense check between waypoints
(:func:`vsplan.planning.dense_check.segment_violations`) runs after each solve; as in the paper's
method, the straight pose at the worst sample of each violating segment becomes a new waypoint
(here a new variable of the QP, smoothed with the others), until no sample violates.

Solved by a primal-dual active-set method from the paper's projection's active rows
(:func:`solve_active_set`: each iteration one sparse LU of the KKT matrix of the active rows),
its answer verified by the KKT conditions; where it cycles (an active set comes
back), does not settle or fails them, ProxSuite's sparse ProxQP decides, warm-started from its
last iterate. A waypoint with no feasible position is named by the paper's
projection (the rows of single waypoints are the only ones in the QP, so they are the only ones
that can conflict).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

from vsplan.constraints import LinearRows, stack_rows
from vsplan.errors import SolverError
from vsplan.planning.problem import PlanningProblem
from vsplan.qp.dense import WARM_MU_IN
from vsplan.qp.settings import ProxSettings
from vsplan.qp.sparse import solve_sparse

__all__ = [
    "ActiveSetAnswer", "PathQP", "path_qp", "second_difference", "smooth_positions", "solve_active_set",
    "solve_proxqp",
]  # fmt: skip

Array = NDArray[np.float64]

#: ProxQP's tolerance [m]: the rows hold to this; the planner's violation tolerance is 1e-9 m.
EPS_ABS = 1e-10
#: ProxQP's relative tolerance: the dual residual ``H x + g + C^T z`` cannot go below rounding,
#: about 1e-16 of ``|H x|``, which reaches 1e4 where the smoothing weights are large (``H``'s
#: condition number about 1e9): with an absolute tolerance alone ProxQP ran its 10,000
#: iterations (8 s) at an answer it cannot improve.
EPS_REL = 1e-13
#: ProxQP's infeasibility tolerance: the QP is feasible by construction (each waypoint's rows
#: were solved on their own, and no row couples two waypoints), and ProxQP's default 1e-4 gave
#: false ``PRIMAL_INFEASIBLE`` verdicts at its first iteration.
EPS_INFEASIBLE = 1e-12
MAX_ITER = 10_000
#: ProxQP's settings for the whole-path QP, cold and warm-started (from the active-set
#: method's last iterate, with the small proximal parameter of warm starts).
INFEASIBLE = {"eps_primal_inf": EPS_INFEASIBLE, "eps_dual_inf": EPS_INFEASIBLE}
PROXQP = ProxSettings(eps_abs=EPS_ABS, eps_rel=EPS_REL, max_iter=MAX_ITER, **INFEASIBLE)
PROXQP_WARM = replace(PROXQP, guess="given", mu_in=WARM_MU_IN)
#: Rows are met to this [m] by the answer, else it is refused; multipliers are >= -ROW_TOL.
ROW_TOL = 1e-9
#: A row within this [m] of its bound counts as active in ProxQP's answer (the next guess).
ACTIVE_TOL = 1e-9
#: The primal-dual active-set method: iterations before ProxQP decides, and how far below zero
#: an active row's multiplier, or above zero an inactive row's residual [m], may be before the
#: row changes sides (without it, degenerate rows were seen to cycle).
MAX_ACTIVE_SET_ITER = 2000
SETTLE_TOL = 1e-12
#: Steps of iterative refinement of each equality-constrained solve (its KKT matrix can
#: be ill-conditioned where rows of neighbouring waypoints are nearly dependent).
REFINE_STEPS = 2


def second_difference(sig: Array) -> sp.csr_matrix:
    """The matrix (M - 2, M) of the second derivative in ``sigma`` at the interior waypoints."""
    h = np.diff(sig)
    lo, hi = h[:-1], h[1:]
    m = len(sig) - 2
    rows = np.repeat(np.arange(m), 3)
    cols = (np.arange(m)[:, None] + np.arange(3)).ravel()
    vals = np.column_stack([2.0 / (lo * (lo + hi)), -2.0 / (lo * hi), 2.0 / (hi * (lo + hi))]).ravel()
    return sp.csr_matrix((vals, (rows, cols)), shape=(m, len(sig)))


def smooth_positions(
    problem: PlanningProblem,
    sig: Array,
    R: Array,
    t_hat: Array,
    smoothing: float,
    guess: NDArray[np.bool_] | None = None,
    rows: LinearRows | None = None,
) -> tuple[Array, NDArray[np.bool_]]:
    """The waypoint centres (M, 3) [m] of the whole-path QP (module docstring) for waypoints at
    progress ``sig`` (M,) with rotations ``R`` (M, 3, 3) and straight centres ``t_hat`` (M, 3)
    (the ends stay there), and which rows (M - 2, q) of the interior waypoints are active at the
    answer; ``guess``: rows guessed active (M - 2, q); ``rows``: the interior waypoints' rows
    (M - 2, q, 3), default their binding rows (:func:`path_qp`). Raises :class:`SolverError`
    when no solver solves it."""
    qp = path_qp(problem, sig, R, t_hat, smoothing, rows)
    q = qp.C.shape[0] // max(len(sig) - 2, 1)
    if len(sig) <= 2:
        return t_hat.copy(), np.zeros((0, q), dtype=bool)
    answer = solve_active_set(qp, None if guess is None else guess.ravel())
    if answer.solved:
        x, active = answer.x, answer.active
    else:
        try:
            x = solve_proxqp(qp, answer)
        except SolverError:  # a start far off (the method stopped at dependent rows) misled ProxQP
            x = solve_proxqp(qp)
        active = qp.C @ x - qp.u > -ACTIVE_TOL
    out = t_hat.copy()
    out[1:-1] = x.reshape(-1, 3)
    return out, active.reshape(len(sig) - 2, q)


@dataclass(frozen=True, eq=False)
class PathQP:
    """``min 1/2 x^T H x + g^T x`` subject to ``C x <= u``, ``x`` the interior centres (3 (M - 2),),
    each row acting on the centre of one waypoint, ``group`` (rows,)."""

    H: sp.csc_matrix
    g: Array
    C: sp.csr_matrix
    u: Array
    group: NDArray[np.int64]

    def objective(self, x: Array) -> float:
        return float(0.5 * x @ (self.H @ x) + self.g @ x)


def path_qp(
    problem: PlanningProblem,
    sig: Array,
    R: Array,
    t_hat: Array,
    smoothing: float,
    rows: LinearRows | None = None,
) -> PathQP:
    """The whole-path QP of :func:`smooth_positions` on ``rows`` (M - 2, q, 3) of the interior
    waypoints, default their binding rows for their rotations ``R[1:-1]``."""
    M = len(sig)
    if rows is None:
        rows = stack_rows(problem.constraints(sig[1:-1]), R[1:-1], binding=True)
    q = rows.G.shape[1]
    n = 3 * max(M - 2, 0)
    if M <= 2:
        empty = sp.csc_matrix((0, 0))
        return PathQP(empty, np.zeros(0), empty.tocsr(), np.zeros(0), np.zeros(0, dtype=np.int64))
    w = np.gradient(sig)  # the progress each waypoint stands for
    D = sp.kron(second_difference(sig), sp.identity(3), format="csr")  # (n, 3M)
    inner = np.arange(3, 3 * M - 3)
    ends = np.r_[0:3, 3 * M - 3 : 3 * M]
    D_in, D_end = D[:, inner], D[:, ends]
    Wd = sp.diags(np.repeat(w[1:-1], 3) * smoothing**4)
    Wc = sp.diags(np.repeat(w[1:-1], 3))
    x_end = t_hat[[0, -1]].ravel()
    H = sp.csc_matrix(2.0 * (Wc + D_in.T @ Wd @ D_in))
    g = -2.0 * (Wc @ t_hat[1:-1].ravel()) + 2.0 * (D_in.T @ (Wd @ (D_end @ x_end)))
    C_rows = np.repeat(np.arange((M - 2) * q), 3)
    C_cols = (3 * np.repeat(np.arange(M - 2), q)[:, None] + np.arange(3)).ravel()
    C = sp.csr_matrix((rows.G.reshape(-1), (C_rows, C_cols)), shape=((M - 2) * q, n))
    u = rows.h.reshape(-1)
    return PathQP(H, g, C, u, np.repeat(np.arange(M - 2), q))


@dataclass(frozen=True, eq=False)
class ActiveSetAnswer:
    """What :func:`solve_active_set` ended with: the iterate ``x``, the multipliers ``lam`` of
    every row and the ``active`` rows; ``solved`` when it meets the KKT conditions."""

    x: Array
    lam: Array
    active: NDArray[np.bool_]
    solved: bool


def solve_active_set(qp: PathQP, guess: NDArray[np.bool_] | None) -> ActiveSetAnswer:
    """``qp`` by the primal-dual active-set method, from the rows ``guess`` (default: the most
    violated row of each waypoint at the unconstrained minimum): each iteration solves the
    equality-constrained QP of the active rows, keeps the active rows whose multiplier is
    positive and adds the most violated row of each waypoint, until that set repeats. Each
    solve is one sparse LU of the KKT matrix ``[[H, C_A^T], [C_A, 0]]`` (``H`` is banded, each
    active row acts on one waypoint: its cost grows with the waypoints, not with the cube of the
    active rows, as a dense Schur complement's did: 65 s for ``paper`` at ``step = 0.001``, 1737
    active rows), refined iteratively. Not ``solved`` when an active set comes back (the
    method cycles, which degenerate rows were seen to make it do), it does not settle in
    :data:`MAX_ACTIVE_SET_ITER` iterations, the KKT matrix is singular (a waypoint's dependent
    active rows, two box faces and two borders at one vertex), or the answer fails the KKT
    conditions: then ProxQP decides, warm-started from its last iterate, or cold where that start
    makes it fail (dependent rows left the method's last iterate far off, and ProxQP
    warm-started there reported the feasible QP primal infeasible)."""
    H, g, C, u, group = qp.H, qp.g, qp.C, qp.u, qp.group
    x0 = -spla.splu(H).solve(g)
    active = _worst_per_group(C @ x0 - u, group, 0.0) if guess is None else guess.copy()
    seen: set[bytes] = set()
    x, lam = x0, np.zeros(len(u))
    for _ in range(MAX_ACTIVE_SET_ITER):
        rows = np.flatnonzero(active)
        lam, x = np.zeros(len(u)), x0
        if len(rows):
            solved = _kkt_solve(H, g, C[rows], u[rows])
            if solved is None:
                return ActiveSetAnswer(x0, np.zeros(len(u)), active, False)
            x, lam[rows] = solved
        r = C @ x - u
        new = active & (lam > -SETTLE_TOL)  # keep the rows of positive multipliers
        new |= _worst_per_group(np.where(active, -np.inf, r), group, SETTLE_TOL)  # add violated ones
        if np.array_equal(new, active):
            ok = r.max(initial=-np.inf) <= ROW_TOL and lam.min(initial=0.0) >= -ROW_TOL
            return ActiveSetAnswer(x, lam, active, ok)
        key = np.flatnonzero(new).tobytes()
        if key in seen:
            break
        seen.add(key)
        active = new
    return ActiveSetAnswer(x, np.maximum(lam, 0.0), active, False)


def _kkt_solve(H: sp.csc_matrix, g: Array, C_A: sp.csr_matrix, u_A: Array) -> tuple[Array, Array] | None:
    """``x`` and the multipliers ``lam`` of ``min 1/2 x^T H x + g^T x`` subject to ``C_A x = u_A``:
    ``[[H, C_A^T], [C_A, 0]] [x, lam] = [-g, u_A]`` by a sparse LU (SuperLU) with
    :data:`REFINE_STEPS` steps of iterative refinement; ``None`` when the matrix is singular."""
    K = sp.bmat([[H, C_A.T], [C_A, None]], format="csc")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", spla.MatrixRankWarning)
            lu = spla.splu(K)
    except RuntimeError:  # exactly singular: dependent active rows
        return None
    rhs = np.concatenate([-g, u_A])
    z = lu.solve(rhs)
    for _ in range(REFINE_STEPS):
        z = z + lu.solve(rhs - K @ z)
    if not np.all(np.isfinite(z)):
        return None
    return z[: len(g)], z[len(g) :]


def _worst_per_group(r: Array, group: NDArray[np.int64], tol: float) -> NDArray[np.bool_]:
    """The row of largest residual ``r`` of each group, where it exceeds ``tol``: rows added to
    the active set one per waypoint at a time (several rows of one waypoint added at once can be
    dependent, its 3 coordinates bound by 4 rows, and the KKT matrix singular)."""
    order = np.lexsort((-r, group))  # by group, largest residual first
    first = np.ones(len(order), dtype=bool)
    first[1:] = group[order[1:]] != group[order[:-1]]
    out = np.zeros(len(r), dtype=bool)
    pick = order[first]
    out[pick[r[pick] > tol]] = True
    return out


def solve_proxqp(path: PathQP, start: ActiveSetAnswer | None = None) -> Array:
    """ProxSuite's sparse ProxQP on ``path`` (:data:`PROXQP`), warm-started from ``start`` (its
    iterate and multipliers) when given (:data:`PROXQP_WARM`)."""
    settings, guess = (PROXQP, None) if start is None else (PROXQP_WARM, (start.x, start.lam))
    answer = solve_sparse(path.H, path.g, path.C, path.u, settings, guess)
    worst = float((path.C @ answer.x - path.u).max(initial=-np.inf))
    if not answer.solved or worst > ROW_TOL:
        raise SolverError(
            f"ProxQP did not solve the whole-path QP ({answer.status}, worst row {worst:.3g} m)"
        )
    return answer.x
