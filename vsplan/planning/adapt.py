"""Turning the camera where the geodesic rotation leaves a waypoint no feasible position
(``[planner] rotation = "adapt"``).

The paper keeps the straight path's rotation and moves only camera centres (eq. 12). With a
workspace box, or an arm, there are waypoints where no centre keeps every feature inside the
planning margin for that rotation, while a camera turned toward the target would. For each such
interior waypoint (the two ends are the given views and keep their rotations) the planner finds
the smallest turn ``omega`` (a rotation vector in the camera frame, ``R exp([omega]x)``) that
leaves a centre ``ADAPT_SLACK_M`` inside every row (with the planning margin):

    min |omega|^2   s.t.   f(omega) <= -ADAPT_SLACK_M,

where ``f(omega) = min_t max_j (g_j . t - h_j)`` is the signed depth of the waypoint's feasible
set for the turned rotation (rows of unit norm: negative inside, the radius of the largest ball
that fits; positive outside, the least violation of the worst row). ``f`` is a linear program in
``(t, s)`` with 4 unknowns and 5 rows (11 with a workspace box, whatever the number of points),
solved exactly by :func:`feasibility_depth`: every vertex (4 active rows) computed and the
least feasible one kept, for all waypoints at once. The turn is found by sequential quadratic
programming: at ``omega_k`` linearize ``f`` (forward differences of ``FD_STEP_RAD``) and step to
the least-norm ``omega`` of the linearized constraint, in closed form ``omega = g b / |g|^2``
with ``g . omega <= b``, the step limited to ``TRUST_RAD``; at convergence ``omega`` is
parallel to the gradient, the first-order condition of the least turn. Where ``omega`` sits
on a kink of ``f`` (its active rows change there) the steps alternate between the two pieces,
so each step keeps the ``CUTS`` latest linearizations and goes to the least-norm point of
them all (:func:`vsplan.qp.project_batch`, exact): the kink. The answer is the least turn over
all iterates that keeps at least ``ACCEPT`` of the slack. Its direction is free (a turn that
only centres the target was seen to leave no centre where the least turn, in another
direction, did: ``rail_roll``). The slack keeps the turned waypoints off the edge of
feasibility, so that the segments between them are feasible too (the dense check verifies it).

The turned rotation becomes a key of the path's rotation
(:class:`vsplan.rotation_path.KeyedRotation`): between keys the rotation is the geodesic, so
the turn fades linearly in progress toward the neighbouring keys (the path's ends keep theirs),
the rotation stays continuous and waypoints far from the turned ones keep nearly the geodesic.
A key changes the rotation of the waypoints between keys, so the check repeats on the new
rotation (only the waypoints still infeasible get keys) until every waypoint has a feasible
centre, for at most ``MAX_ROUNDS`` rounds. A waypoint whose turn does not converge to a
feasible rotation within ``MAX_SQP_ITER`` iterations raises
:class:`~vsplan.errors.InfeasibleError`, naming the waypoint and the groups at fault.
"""

from __future__ import annotations

import itertools
from functools import cache

import numpy as np
from numpy.typing import NDArray

from vsplan.constraints import LinearRows, normalized_rows, stack_rows
from vsplan.planning.infeasible import HINT, infeasible_waypoint
from vsplan.planning.problem import PlanningProblem
from vsplan.qp import KKT_TOL, VIOLATION_TOL, project_batch
from vsplan.rotation_path import KeyedRotation
from vsplan.rotations import exp_so3

__all__ = ["ADAPT_SLACK_M", "adapt_rotation", "feasibility_depth", "smallest_turns"]

Array = NDArray[np.float64]

#: A turned waypoint has a centre this far [m] inside every one of its rows.
ADAPT_SLACK_M = 1e-4
#: The forward-difference step of the depth's gradient [rad].
FD_STEP_RAD = 1e-6
#: The largest step of one SQP iteration [rad].
TRUST_RAD = 0.1
#: SQP iterations before a waypoint's turn counts as not found, and the step [rad] below which
#: it has converged.
MAX_SQP_ITER = 60
STEP_TOL_RAD = 1e-7
#: SQP cuts kept (the latest linearizations), and the share of the slack a turn must keep to be
#: accepted (the least-norm iterate that keeps it, over all iterations).
CUTS = 3
ACCEPT = 0.5
#: Rounds of turning waypoints that the previous keys left infeasible.
MAX_ROUNDS = 20
#: Without a guess, :func:`feasibility_depth` solves every this many problems first.
SEED_EVERY = 8
#: :func:`feasibility_depth` reports at most this depth [m] (the LP is bounded below by it).
DEPTH_CAP_M = 10.0


def adapt_rotation(problem: PlanningProblem, sig: Array, also: Array | None = None) -> KeyedRotation | None:
    """The rotation of the path with the waypoints at progress ``sig`` (M,) (first 0, last 1)
    turned where no centre is feasible (see the module docstring), or ``None`` when the geodesic
    leaves every waypoint a feasible centre. Each round checks the waypoints, the progresses
    ``also`` (where the planner's dense check found none) and the middle of every pair of
    neighbouring keys (where the interpolated rotation is farthest from both)."""
    keys: dict[float, Array] = {0.0: problem.straight.rotation(0.0), 1.0: problem.straight.rotation(1.0)}
    path = problem.straight
    for round_ in range(MAX_ROUNDS + 1):
        k = np.array(sorted(keys))
        check = np.union1d(np.union1d(sig, () if also is None else also), 0.5 * (k[:-1] + k[1:]))
        R = path.rotation(check)
        bad = _infeasible(problem, check, R)
        if len(bad) == 0:
            return None if path is problem.straight else path
        if round_ < MAX_ROUNDS and not any(float(check[i]) in keys for i in bad):
            omega, found = smallest_turns(problem, check[bad], R[bad])
        else:  # turns that did not hold
            found = np.zeros(len(bad), dtype=bool)
        if not found.all():
            i = int(bad[np.argmin(found)])
            j = int(np.searchsorted(sig, check[i]))
            at = (f"waypoint {j}", j) if sig[j] == check[i] else (f"between waypoints {j - 1} and {j}", None)
            raise infeasible_waypoint(
                problem.constraints(check[i]), R[i], *at, len(sig), float(check[i]),
                hint=HINT, rotation=" with the camera turned toward the target",
            )  # fmt: skip
        for i, turned in zip(bad, R[bad] @ exp_so3(omega), strict=True):
            keys[float(check[i])] = turned
        k = np.array(sorted(keys))
        path = KeyedRotation(k, np.stack([keys[x] for x in k]))
    raise AssertionError("unreachable: the last round returns or raises")


def _infeasible(problem: PlanningProblem, sig: Array, R: Array) -> NDArray[np.intp]:
    """The interior progresses of ``sig`` (increasing) with no feasible centre for their
    rotations ``R`` (of those whose straight centre violates a row: a positive depth)."""
    t_hat = problem.straight.position(sig)
    rows = stack_rows(problem.constraints(sig), R, binding=True)
    violated = rows.residual(t_hat).max(axis=-1, initial=-np.inf) > VIOLATION_TOL
    violated[[0, -1]] = False
    todo = np.flatnonzero(violated)
    if len(todo) == 0:
        return todo
    depth, _ = feasibility_depth(normalized_rows(rows.G[todo], rows.h[todo]))  # exact
    return todo[depth > KKT_TOL]


def smallest_turns(problem: PlanningProblem, sig: Array, R: Array) -> tuple[Array, NDArray[np.bool_]]:
    """The least turns ``omega`` (B, 3) [rad] of the rotations ``R`` (B, 3, 3) at progress
    ``sig`` (B,) that leave a centre ``ADAPT_SLACK_M`` inside every row, and which were found
    (B,): the SQP of the module docstring, for all B waypoints at once."""
    target = -ADAPT_SLACK_M
    omega = np.zeros((len(sig), 3))
    sig3 = np.repeat(sig, 3)
    active, cuts = None, []
    best, best_size = np.zeros_like(omega), np.full(len(sig), np.inf)
    converged = False
    for iteration in range(MAX_SQP_ITER + 1):
        f, active = _depth(problem, sig, R, omega[:, None, :], active)
        size = np.linalg.norm(omega, axis=1)
        better = (f <= ACCEPT * target) & (size < best_size)  # the least turn that keeps the slack
        best[better], best_size[better] = omega[better], size[better]
        if converged or iteration == MAX_SQP_ITER:
            break
        f_probe, _ = _depth(
            problem, sig3, R, omega[:, None, :] + FD_STEP_RAD * np.eye(3), np.repeat(active, 3, axis=0)
        )
        g = (f_probe.reshape(-1, 3) - f[:, None]) / FD_STEP_RAD
        cut = _cut(g, (g * omega).sum(axis=1) + target - f)  # g . w <= g . omega + target - f
        cuts = [cut, *cuts[: CUTS - 1]]
        step = _least_norm(cuts) - omega
        step_size = np.linalg.norm(step, axis=1)
        omega = omega + step * np.minimum(1.0, TRUST_RAD / np.maximum(step_size, 1e-300))[:, None]
        converged = bool(np.all((step_size < STEP_TOL_RAD) & (f <= target + KKT_TOL)))
    return best, np.isfinite(best_size)


def _least_norm(cuts: list[tuple[Array, Array]]) -> Array:
    """The least-norm points (B, 3) of the latest cuts together (the first cut alone where
    they have no common point)."""
    rows = LinearRows(np.stack([c[0] for c in cuts], axis=1), np.stack([c[1] for c in cuts], axis=1))
    together, verified = project_batch(np.zeros((len(rows.h), 3)), rows)
    if verified.all():
        return together
    alone, _ = project_batch(np.zeros((len(rows.h), 3)), LinearRows(rows.G[:, :1], rows.h[:, :1]))
    return np.where(verified[:, None], together, alone)


def _cut(g: Array, b: Array) -> tuple[Array, Array]:
    """The half-spaces ``g . omega <= b`` (B, 3), (B,) with unit normals (``g = 0``: no cut)."""
    n = np.linalg.norm(g, axis=1)
    flat = n == 0.0
    n[flat] = 1.0
    return g / n[:, None], np.where(flat, 1.0, b / n)


def _depth(
    problem: PlanningProblem, sig: Array, R: Array, omega: Array, guess: NDArray[np.intp] | None
) -> tuple[Array, NDArray[np.intp]]:
    """:func:`feasibility_depth` (B * K,) of the rows of waypoints at progress ``sig`` (B * K,)
    for the rotations ``R`` (B, 3, 3) turned by ``omega`` (B, K, 3), and the active sets."""
    turned = (R[:, None] @ exp_so3(omega)).reshape(-1, 3, 3)
    rows = stack_rows(problem.constraints(sig), turned, binding=True)
    return feasibility_depth(normalized_rows(rows.G, rows.h), guess)


def feasibility_depth(
    rows: LinearRows, guess: NDArray[np.intp] | None = None
) -> tuple[Array, NDArray[np.intp]]:
    """``min_t max_j (g_j . t - h_j)`` (...) [m] of rows (..., m, 3) of unit norm, at least
    ``-DEPTH_CAP_M``, and the 4 active constraints (..., 4) of the answer (row ``m`` is the cap).

    The linear program ``min s  s.t.  g_j . t - s <= h_j, s >= -DEPTH_CAP_M`` in ``(t, s)`` has
    its optimum at a vertex, 4 active constraints ``S``: ``x = A_S^-1 b_S``. A vertex that is
    feasible with multipliers ``lambda = -A_S^-T e_s >= 0`` is optimal (the KKT conditions), so
    a ``guess`` (..., 4) (the active sets of a neighbouring problem) is verified that way; the
    others are solved at every vertex, the least feasible ``s`` kept. Without a guess, every
    ``SEED_EVERY``-th problem of the batch is solved first and guesses its followers' (a batch
    in order of progress, whose neighbours mostly share their active rows).
    Exact for few rows (the planner's binding rows: 5, or 11 with a box)."""
    G, h = np.asarray(rows.G, dtype=float), np.asarray(rows.h, dtype=float)
    batch, m = h.shape[:-1], h.shape[-1]
    A = np.concatenate([G, -np.ones((*batch, m, 1))], axis=-1)
    cap = np.broadcast_to(np.array([0.0, 0.0, 0.0, -1.0]), (*batch, 1, 4))
    A = np.concatenate([A, cap], axis=-2).reshape(-1, m + 1, 4)  # (P, m + 1, 4)
    b = np.concatenate([h, np.full((*batch, 1), DEPTH_CAP_M)], axis=-1).reshape(-1, m + 1)
    if guess is None and len(b) > SEED_EVERY:  # neighbours in the batch share active sets
        seeds = np.arange(0, len(b), SEED_EVERY)
        _, seeded = _solve_lp(A[seeds], b[seeds], None)
        guess = seeded[np.arange(len(b)) // SEED_EVERY]
    depth, active = _solve_lp(A, b, None if guess is None else np.asarray(guess).reshape(-1, 4))
    return depth.reshape(batch), active.reshape(*batch, 4)


def _solve_lp(A: Array, b: Array, guess: NDArray[np.intp] | None) -> tuple[Array, NDArray[np.intp]]:
    """:func:`feasibility_depth` of ``A x <= b`` (P, n, 4), (P, n) in ``x = (t, s)``: the guessed
    active sets (P, 4) verified, every vertex of the others."""
    depth, active = np.full(len(b), np.inf), np.zeros((len(b), 4), dtype=np.intp)
    todo = np.arange(len(b))
    if guess is not None:
        x, ok = _vertices(A, b, guess[:, None, :])
        M_T = np.swapaxes(np.take_along_axis(A, guess[..., None], axis=1), -1, -2)  # (P, 4, 4)
        regular = np.abs(np.linalg.det(M_T)) > 1e-10
        lam = np.linalg.solve(np.where(regular[:, None, None], M_T, np.eye(4)), -np.eye(4)[3])
        ok = ok[:, 0] & regular & (lam >= -KKT_TOL).all(axis=-1)
        depth[ok], active[ok] = x[ok, 0, 3], guess[ok]
        todo = np.flatnonzero(~ok)
    if len(todo):
        S = _quadruples(A.shape[1])
        x, ok = _vertices(A[todo], b[todo], S[None])
        s = np.where(ok, x[..., 3], np.inf)
        best = np.argmin(s, axis=-1)
        depth[todo], active[todo] = s[np.arange(len(todo)), best], S[best]
    return depth, active


def _vertices(A: Array, b: Array, S: NDArray[np.intp]) -> tuple[Array, NDArray[np.bool_]]:
    """The vertices ``x`` (P, C, 4) of the constraints ``A x <= b`` (P, n, 4), (P, n) with the
    active sets ``S`` (P or 1, C, 4), and which are regular and feasible (P, C)."""
    P = len(b)
    S = np.broadcast_to(S, (P, *S.shape[1:]))
    rows = np.arange(P)[:, None, None]
    M, rhs = A[rows, S], b[rows, S]  # (P, C, 4, 4), (P, C, 4)
    regular = np.abs(np.linalg.det(M)) > 1e-10
    x = np.linalg.solve(np.where(regular[..., None, None], M, np.eye(4)), rhs[..., None])[..., 0]
    feasible = regular & (np.einsum("pmk,pck->pcm", A, x) - b[:, None, :] <= 1e-9).all(axis=-1)
    return x, feasible


@cache
def _quadruples(n: int) -> Array:
    """Every set of 4 of ``n`` indices (C, 4)."""
    return np.array(list(itertools.combinations(range(n), 4)), dtype=int)
