"""The planner: the straight path of eq. (11), corrected by the visibility QP of eq. (12).

1. Waypoints of eq. (11) at progress ``sigma_i`` (:mod:`vsplan.planning.straight`).
2. Every interior waypoint whose straight-line position violates a constraint row (with the
   planning margin) is replaced by the exact projection of that position onto the feasible set
   for the waypoint's rotation (eq. 12-16), on the binding rows (5, plus 6 for a workspace box,
   whatever the number of points): all at once by active-set enumeration, verified by the KKT
   conditions (:func:`vsplan.qp.project_batch`), and with ProxSuite (:class:`vsplan.qp.
   ProjectionQP`) where that fails or the waypoint is infeasible. The two end waypoints are the
   given poses and are never moved.
3. Dense check between waypoints (the rotation changes along a segment): each segment is sampled
   and checked (:func:`vsplan.planning.dense_check.segment_violations`); where a sample violates a row
   by more than the interpolation of that row's residuals at the two ends allows (zero between
   feasible waypoints; the ends of the path may sit between the margin and the planning
   margin), the straight pose at the worst sample becomes a new waypoint, projected if needed.
   Repeated, on the segments next to the inserted waypoints (the others are unchanged), until no
   sample violates.

With many target points the planner works with the support points only
(:mod:`vsplan.planning.support`): those that can decide a row somewhere on the path, so the QPs and the
checks are the same; the dense samples are counted from the image motion of these points, and
the dense check looks at the others where a row is allowed a positive residual.

The planning margin may vary along the path (``problem.margin_profile``, see
:mod:`vsplan.planning.uncertainty`): the constraints of a waypoint or sample are those at its progress.

With an arm carrying the camera (``problem.mount``, ``plan_joints``), the plan then gains a
configuration per waypoint and moves the waypoints where the joints would leave their range
(:mod:`vsplan.planning.joints`).

With ``problem.method == "path"`` (``[planner] method``), step 2 is the whole-path QP of
:mod:`vsplan.planning.path_qp` instead (every interior centre at once, smooth), and in step 3 the dense
check's worst samples become new variables of that QP, solved again until none violates.

With ``problem.rotation == "adapt"`` (``[planner] rotation``), where step 2 or 3 finds a
waypoint with no feasible position for the geodesic rotation, the camera is turned toward the
target at every waypoint that has none (:mod:`vsplan.planning.adapt`) and the path is planned again
with that rotation (``problem.rotation_path``; the plan's problem holds it), until every
waypoint, and every waypoint the dense check inserts, has one. A geodesic that is feasible
costs nothing more.

Where the plan brings the images of two markers closer than ``[constraints] separation_px``,
it is planned again with rows that keep them apart, linearized about the last plan, until the
gaps hold (:mod:`vsplan.planning.separation`); a plan that keeps them is unchanged.

A waypoint with no feasible position raises :class:`~vsplan.errors.InfeasibleError` naming the
waypoint and the constraint groups that cannot hold together.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from vsplan.constraints import LinearRows, stack_rows
from vsplan.errors import InfeasibleError
from vsplan.linalg import row_max
from vsplan.planning.adapt import adapt_rotation
from vsplan.planning.dense_check import segment_violations
from vsplan.planning.infeasible import GEODESIC_HINT, HINT, infeasible_waypoint
from vsplan.planning.joints import plan_configurations
from vsplan.planning.path_qp import smooth_positions
from vsplan.planning.problem import PlanningProblem
from vsplan.planning.result import Plan
from vsplan.planning.separation import separated
from vsplan.planning.support import support_points
from vsplan.qp import VIOLATION_TOL, ProjectionQP, project_batch

__all__ = ["plan"]

Array = NDArray[np.float64]

#: A row of the paper's projection within this [m] of its bound is guessed active in the
#: whole-path QP.
ACTIVE_GUESS_TOL = 1e-7
MAX_REFINEMENT_ROUNDS = 40
#: Plans made again when the dense check finds a waypoint with no centre for the turned rotation.
MAX_TURN_RETRIES = 5


def plan(problem: PlanningProblem) -> Plan:
    """Plan the path of ``problem`` (see the module docstring)."""
    start = time.perf_counter()

    def once(p: PlanningProblem, previous: Plan | None) -> Plan:
        if previous is None or p.rotation != "adapt":
            return _plan_rotation(start, p)
        turned = p.replaced(adapted_rotation=previous.problem.adapted_rotation)  # not turned again
        try:
            return _plan(start, turned, turned.straight.sigmas(turned.step))
        except _NoCentreError as e:
            raise e.error from None

    out, gap, short = separated(problem, once)
    return replace(
        out,
        plan_time_ms=(time.perf_counter() - start) * 1e3,
        min_separation_px=gap,
        separation_short_px=short,
    )


def _plan_rotation(start: float, problem: PlanningProblem) -> Plan:
    """:func:`plan` without the markers' separation rounds."""
    sig = problem.straight.sigmas(problem.step)
    if problem.rotation != "adapt":
        return _plan(start, problem, sig)
    also, turned = np.zeros(0), None  # progresses where a plan found no centre for its rotation
    for attempt in range(MAX_TURN_RETRIES):  # the geodesic first: the camera turned only if it fails
        if attempt and (turned := adapt_rotation(problem, sig, also)) is None:
            break  # the waypoint has a centre by the exact test, but not by the plan's: no turn
        try:
            return _plan(start, problem if turned is None else problem.replaced(adapted_rotation=turned), sig)
        except _NoCentreError as e:
            also, last = np.union1d(also, e.sigma), e.error
    raise last


class _NoCentreError(Exception):
    """With ``rotation = "adapt"``, a waypoint (of eq. 11 or inserted by the dense check) has no
    feasible centre for the path's rotation: the rotation is turned there and the path planned
    again."""

    def __init__(self, sigma: float, error: InfeasibleError) -> None:
        super().__init__(str(error))
        self.sigma, self.error = sigma, error


def _plan(start: float, problem: PlanningProblem, sig: Array) -> Plan:
    """:func:`plan` with the rotation of ``problem.rotation_path`` and the waypoints ``sig``."""
    straight = problem.straight
    n_steps = len(sig)
    t_straight = straight.position(sig)
    full = problem
    keep = support_points(problem)
    if len(keep) < len(problem.points_w):  # the same rows bind, with fewer points
        problem = problem.replaced(points_w=problem.points_w[keep])
    rotation = problem.rotation_path
    qp = ProjectionQP()
    solve_us: list[float] = []

    R = rotation.rotation(sig)
    if problem.method == "path":
        sig, R, t_straight, t_planned, inserted = _smooth(problem, full, qp, sig, R, t_straight, solve_us)
        corrected = np.linalg.norm(t_planned - t_straight, axis=1) > VIOLATION_TOL
        return _finish(start, full, sig, R, t_straight, t_planned, corrected, inserted, solve_us)
    t_planned, corrected = _correct(problem, qp, sig, R, t_straight, np.arange(n_steps), solve_us)
    inserted = np.zeros(n_steps, dtype=bool)

    near = np.arange(n_steps)  # the waypoints whose segments are checked: all, then around the inserted
    for _ in range(MAX_REFINEMENT_ROUNDS):
        others = None if problem is full else full
        new_sig = segment_violations(problem, sig[near], R[near], t_planned[near], others, np.diff(near) == 1)
        if len(new_sig) == 0:
            break
        R_new, t_new_straight = rotation.rotation(new_sig), straight.position(new_sig)
        labels = [f"between {_label(sig, s)}" for s in new_sig]
        t_new, c_new = _correct(problem, qp, new_sig, R_new, t_new_straight, labels, solve_us, interior=True)
        order, (sig, R, t_straight, t_planned, corrected, inserted) = _inserted(
            (sig, new_sig), (R, R_new), (t_straight, t_new_straight), (t_planned, t_new), (corrected, c_new),
            (inserted, np.ones(len(new_sig), dtype=bool)),
        )  # fmt: skip
        near = _around(np.flatnonzero(order >= len(order) - len(new_sig)), len(sig))
    else:
        raise _not_refined(problem, "")

    return _finish(start, full, sig, R, t_straight, t_planned, corrected, inserted, solve_us)


def _finish(
    start: float,
    full: PlanningProblem,
    sig: Array,
    R: Array,
    t_straight: Array,
    t_planned: Array,
    corrected: Array,
    inserted: Array,
    solve_us: list[float],
) -> Plan:
    """The plan of these waypoints (with the arm's configurations when it plans them)."""
    for a in (sig, R, t_straight, t_planned, corrected, inserted):
        a.setflags(write=False)  # the plan's waypoints share them
    out = Plan(full, sig, R, t_straight, t_planned, corrected, inserted, tuple(solve_us), 0.0)
    if full.mount is not None and full.plan_joints:
        out = plan_configurations(out)
    return replace(out, plan_time_ms=(time.perf_counter() - start) * 1e3)


def _smooth(
    problem: PlanningProblem,
    full: PlanningProblem,
    qp: ProjectionQP,
    sig: Array,
    R: Array,
    t_straight: Array,
    solve_us: list[float],
) -> tuple[Array, Array, Array, Array, Array]:
    """The waypoints ``sig``, ``R``, ``t_straight``, their centres of the whole-path QP
    (:mod:`vsplan.planning.path_qp`) and which were inserted, with the dense check's worst samples
    inserted as waypoints until none violates. An end of the path may sit inside the planning
    margin (the views need only the margin): a waypoint near an end is allowed the straight
    path's excess over each of its rows there, times a weight falling linearly from 1 at the end
    to 0 at the smoothing length from it, so that the smooth path reaches the end instead of
    jumping to it in the last segment."""
    t_projected, _ = _correct(problem, qp, sig, R, t_straight, np.arange(len(sig)), [])  # or names one
    active = None  # the first round: the projection's active rows
    inserted = np.zeros(len(sig), dtype=bool)
    for _ in range(MAX_REFINEMENT_ROUNDS):
        rows = stack_rows(problem.constraints(sig[1:-1]), R[1:-1], binding=True)  # (M - 2, q, 3)
        if active is None:
            active = rows.residual(t_projected[1:-1]) > -ACTIVE_GUESS_TOL
        near = np.maximum(0.0, 1.0 - np.minimum(sig[1:-1], 1.0 - sig[1:-1]) / problem.smoothing)
        allowance = near[:, None] * np.maximum(rows.residual(t_straight[1:-1]), 0.0)  # (M - 2, q)
        relaxed = LinearRows(rows.G, rows.h + allowance)
        begin = time.perf_counter()
        t, active = smooth_positions(problem, sig, R, t_straight, problem.smoothing, active, relaxed)
        solve_us.append((time.perf_counter() - begin) * 1e6)
        new_sig = segment_violations(problem, sig, R, t, None if problem is full else full)
        if len(new_sig) == 0:
            return sig, R, t_straight, t, inserted
        R_new, t_new = problem.rotation_path.rotation(new_sig), problem.straight.position(new_sig)
        labels = [f"between {_label(sig, s)}" for s in new_sig]
        _correct(problem, qp, new_sig, R_new, t_new, labels, [], interior=True)  # each has a centre
        order, (sig, R, t_straight, inserted) = _inserted(
            (sig, new_sig), (R, R_new), (t_straight, t_new), (inserted, np.ones(len(new_sig), dtype=bool))
        )
        guess = np.concatenate([active, np.zeros((len(new_sig), active.shape[1]), dtype=bool)])
        j = order[1:-1]  # the new interior waypoints: old ones (1 .. M - 2) and inserted (M ..)
        active = guess[np.where(j < len(order) - len(new_sig), j - 1, j - 2)]
    raise _not_refined(problem, " of the whole-path QP")


def _around(new: NDArray[np.intp], M: int) -> NDArray[np.intp]:
    """The waypoints (sorted) next to and at the ``new`` ones of M: the ends of the only segments
    a dense check has not seen (the others are as they were, and did not violate)."""
    return np.unique(np.clip(np.concatenate([new - 1, new, new + 1]), 0, M - 1))


def _inserted(*columns: tuple[Array, Array]) -> tuple[NDArray[np.intp], tuple[Array, ...]]:
    """Waypoints inserted in order of progress: ``columns`` are pairs (the waypoints' values,
    the new ones'), the first pair the progresses; the order that sorts old and new together,
    and each column sorted by it."""
    order = np.argsort(np.concatenate(columns[0]), kind="stable")
    return order, tuple(np.concatenate(pair)[order] for pair in columns)


def _not_refined(problem: PlanningProblem, what: str) -> InfeasibleError:
    """The error when the dense check still finds violations after the last refinement."""
    return InfeasibleError(
        f"visibility between waypoints could not be ensured after {MAX_REFINEMENT_ROUNDS} "
        f"refinements{what}; try a smaller planner.step",
        waypoint=None,
        groups=tuple(c.group for c in problem.constraints()),
    )


def _label(sig: Array, s: float) -> str:
    i = int(np.searchsorted(sig, s)) - 1
    return f"waypoints {i} and {i + 1}"


def _correct(
    problem: PlanningProblem,
    qp: ProjectionQP,
    sig: Array,
    R: Array,
    t_hat: Array,
    labels,
    solve_us: list[float],
    *,
    interior: bool = False,
) -> tuple[Array, Array]:
    """Project each position that violates a row; the two path ends stay (unless ``interior``)."""
    rows = stack_rows(problem.constraints(sig), R, binding=True)  # the same feasible set in 5 (+6) rows
    violation = row_max(rows.residual(t_hat), initial=-np.inf)
    t = t_hat.copy()
    fixed = np.zeros(len(sig), dtype=bool) if interior else np.isin(sig, (0.0, 1.0))
    corrected = (violation > VIOLATION_TOL) & ~fixed
    todo = np.flatnonzero(corrected)
    if len(todo) == 0:
        return t, corrected
    start = time.perf_counter()
    t_batch, verified = project_batch(t_hat[todo], LinearRows(rows.G[todo], rows.h[todo]))
    share_us = (time.perf_counter() - start) * 1e6 / len(todo)
    t[todo[verified]] = t_batch[verified]
    solve_us += [share_us] * int(verified.sum())
    for i in todo[~verified]:  # infeasible, or numerically delicate: ProxSuite decides
        rows_i = LinearRows(rows.G[i], rows.h[i])
        try:
            answer = qp.solve(t_hat[i], rows_i)
        except InfeasibleError:
            label = labels[i] if isinstance(labels[i], str) else f"waypoint {labels[i]}"
            error = infeasible_waypoint(
                problem.constraints(sig[i]),
                R[i],
                label,
                int(labels[i]) if not isinstance(labels[i], str) else None,
                len(sig),
                float(sig[i]),
                **_rotation_hint(problem),
            )
            if problem.rotation == "adapt":
                raise _NoCentreError(float(sig[i]), error) from None
            raise error from None
        t[i] = answer.t
        solve_us.append(answer.solve_us)
    return t, corrected


def _rotation_hint(problem: PlanningProblem) -> dict[str, str]:
    """What an infeasible waypoint's error says of the rotation, and what to try."""
    if problem.rotation == "geodesic":
        return {"hint": GEODESIC_HINT, "rotation": ""}
    return {"hint": HINT, "rotation": " with the camera turned toward the target"}
