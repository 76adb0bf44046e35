"""Joint limits in the plan: a configuration per waypoint, the camera path moved where the joints bind.

The paper's formulation "allows the introduction of more constraints, like joint limits of the
arm": here the per-waypoint projection (eq. 12) gains the arm (:func:`vsplan.robot.ik.
joint_aware_step`). After the visibility plan (:mod:`vsplan.planning.planner`), the waypoints are taken in
order of progress, each from the previous one's configuration (the first is the arm's initial
configuration):

1. The plan's pose is reached exactly (:func:`vsplan.robot.ik.reach_pose`), the redundant
   joint moved in the null space toward the posture ``(1 - sigma) q_initial + sigma q_goal``,
   where ``q_goal`` is a configuration of the desired view (see :func:`plan_configurations`),
   so that the self-motion heads early for the configuration the path must end in; where the
   least-norm path crosses a limit, the pose is sought again by steps that stay inside the
   joint range (:func:`vsplan.robot.ik.reach_pose_in_range`). Where that keeps every joint
   ``joint_margin_rad`` inside its limits, the waypoint keeps its position (so without binding
   joints the plan is the visibility plan, to the last bit).
2. Otherwise the joint-aware projection of the straight-line position: the waypoint's rotation
   held, the visibility, depth and workspace rows at its progress, the joints in their range.
   The last waypoint (the desired pose) is reached exactly or the plan is infeasible.
3. Where a position moved, the dense check between waypoints runs on the new path
   (:func:`vsplan.planning.dense_check.segment_violations`) and inserts waypoints as in the planner.
4. Where that has no solution (a waypoint whose rotation no configuration in range realizes
   with the features in the margin: the wrist would have to roll the long way, or a joint binds
   near the edge of the workspace), the whole path is planned in joint space instead
   (:mod:`vsplan.planning.joint_path`), the camera turning as the joints let it.

Between two waypoints the arm's joints move by the small difference of their configurations,
and stay inside the joint range, which is convex (the closed loop's differential IK realizes
the camera path, drawn toward these configurations: :mod:`vsplan_sim.rigs.panda`).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from vsplan.constraints import stack_rows
from vsplan.errors import InfeasibleError, SolverError
from vsplan.planning.dense_check import segment_violations
from vsplan.planning.joint_path import JointPath, joint_space_path
from vsplan.planning.problem import PlanningProblem
from vsplan.planning.result import Plan
from vsplan.qp import VIOLATION_TOL
from vsplan.qp.dense import DenseQP
from vsplan.robot.ik import inverse_kinematics, joint_aware_step, reach_pose, reach_pose_in_range

__all__ = ["plan_configurations"]

Array = NDArray[np.float64]

MAX_REFINEMENT_ROUNDS = 40


def plan_configurations(plan: Plan) -> Plan:
    """``plan`` with a configuration per waypoint, moved and refined where the joints bind
    (see the module docstring); ``plan.problem`` must have a ``mount`` and ``q_initial``.

    The configurations are sought for each candidate end configuration in turn (the desired
    view's configuration reached from the initial one by least joint motion, the nearest to the
    initial one of several IK solutions, the nearest to the arm's neutral configuration, then
    none: least joint motion only); the first that gets through is kept. Where none does, the
    path is planned in joint space (:mod:`vsplan.planning.joint_path`: the camera's rotation as
    the joints give it), toward each candidate in the same order; if that fails too, the error
    of the waypoint-by-waypoint planning that got farthest is raised. With ``problem.joint_seed``
    (an earlier plan of the same problem, with other margins, was planned in joint space) the
    joint-space path is sought first, from that one."""
    seed = plan.problem.joint_seed
    if seed is not None:  # an earlier plan of the problem needed the joint space: start there
        try:
            return _from_joint_path(plan, joint_space_path(plan.problem, seed[1][-1], start=seed))
        except (InfeasibleError, SolverError):
            pass
    errors, goals = [], []
    for goal in _goals(plan.problem):
        goals.append(goal)
        try:
            return _with_configurations(plan, goal)
        except (InfeasibleError, SolverError) as e:
            errors.append(e)
    for goal in goals:
        if goal is not None:
            try:
                return _from_joint_path(plan, joint_space_path(plan.problem, goal))
            except (InfeasibleError, SolverError):
                continue
    raise max(errors, key=_reach)


def _reach(error: Exception) -> int:
    """How far along the path ``error`` came [waypoint index]; -1 when it names no waypoint (the
    farthest-reaching failure is reported)."""
    waypoint = getattr(error, "waypoint", None)
    return -1 if waypoint is None else waypoint


def _from_joint_path(plan: Plan, path: JointPath) -> Plan:
    """``plan`` replaced by the joint-space path ``path``: its waypoints, configurations and
    rotation (the plan's problem holds it, as for a turned rotation)."""
    problem = replace(plan.problem, adapted_rotation=path.rotation)
    t_s = problem.straight.position(path.sigma)
    corrected = np.linalg.norm(path.t - t_s, axis=1) > VIOLATION_TOL
    columns = (path.sigma, path.R, t_s, path.t, corrected, path.inserted, path.q)
    for a in columns:
        a.setflags(write=False)
    sig, R, t_s, t, corrected, inserted, q = columns
    return replace(
        plan, problem=problem, sigmas=sig, rotations=R, straight_positions=t_s, planned_positions=t,
        corrected=corrected, inserted=inserted, configurations=q, joint_space=True,
    )  # fmt: skip


def _with_configurations(plan: Plan, goal: Array | None) -> Plan:
    """:func:`plan_configurations` for one end configuration ``goal`` (``None``: no posture)."""
    problem = plan.problem
    solver = DenseQP()
    sig, R = plan.sigmas.copy(), plan.rotations.copy()
    t_s, t = plan.straight_positions.copy(), plan.planned_positions.copy()
    corrected, inserted = plan.corrected.copy(), plan.inserted.copy()
    q = np.zeros((len(sig), problem.mount.arm.dof))
    moved = _configurations(problem, sig, R, t_s, t, corrected, q, np.arange(len(sig)), solver, goal)
    for _ in range(MAX_REFINEMENT_ROUNDS):
        new_sig = segment_violations(problem, sig, R, t) if moved else np.zeros(0)
        if len(new_sig) == 0:
            break
        order = np.argsort(np.concatenate([sig, new_sig]), kind="stable")
        grow = len(new_sig)
        sig = np.concatenate([sig, new_sig])[order]
        R = np.concatenate([R, problem.rotation_path.rotation(new_sig)])[order]
        t_s = np.concatenate([t_s, problem.straight.position(new_sig)])[order]
        t = np.concatenate([t, problem.straight.position(new_sig)])[order]
        q = np.concatenate([q, np.zeros((grow, q.shape[1]))])[order]
        corrected = np.concatenate([corrected, np.zeros(grow, bool)])[order]
        inserted = np.concatenate([inserted, np.ones(grow, bool)])[order]
        fresh = np.flatnonzero(order >= len(order) - grow)
        _configurations(problem, sig, R, t_s, t, corrected, q, fresh, solver, goal)
    else:
        raise InfeasibleError(
            f"visibility between waypoints could not be ensured with the joint limits after "
            f"{MAX_REFINEMENT_ROUNDS} refinements; try a smaller planner.step",
            waypoint=None,
            groups=("visibility", "joints"),
        )
    for a in (sig, R, t_s, t, corrected, inserted, q):
        a.setflags(write=False)
    return replace(
        plan, sigmas=sig, rotations=R, straight_positions=t_s, planned_positions=t,
        corrected=corrected, inserted=inserted, configurations=q,
    )  # fmt: skip


def _configurations(
    problem: PlanningProblem,
    sig: Array,
    R: Array,
    t_s: Array,
    t: Array,
    corrected: NDArray[np.bool_],
    q: Array,
    todo: Array,
    solver: DenseQP,
    goal: Array | None,
) -> bool:
    """Fill the configurations ``q`` (M, n) of the waypoints ``todo`` (increasing), each from its
    predecessor's; ``t`` and ``corrected`` are updated where a position moves (then ``True``)."""
    mount, moved = problem.mount, False
    for i in todo:
        if i == 0:
            q[0] = problem.q_initial
            continue
        rows = stack_rows(problem.constraints(sig[i]), R[i], binding=True)
        feasible = rows.residual(t[i]).max(initial=-np.inf) <= VIOLATION_TOL or i == len(sig) - 1
        posture = None if goal is None else (1.0 - sig[i]) * problem.q_initial + sig[i] * goal
        q_i = reach_pose(mount, q[i - 1], R[i], t[i], posture) if feasible else None
        if q_i is None and feasible:  # the least-norm path crosses a limit: stay inside it
            q_i = reach_pose_in_range(mount, q[i - 1], R[i], t[i], solver)
        if q_i is None and i == len(sig) - 1:
            raise _infeasible(problem, i, len(sig), sig[i], "the desired pose is out of reach")
        if q_i is None:
            try:
                q_i = joint_aware_step(mount, q[i - 1], R[i], t_s[i], rows, solver)
            except (InfeasibleError, SolverError):
                raise _infeasible(
                    problem, i, len(sig), sig[i], "no camera position keeps the features in the margin"
                ) from None
            t[i] = mount.camera_pose(q_i).t
            corrected[i] = corrected[i] or bool(np.linalg.norm(t[i] - t_s[i]) > VIOLATION_TOL)
            moved = True
        q[i] = q_i
    return moved


def _goals(problem: PlanningProblem) -> Iterator[Array | None]:
    """Candidate end configurations, computed as they are asked for (see :func:`plan_configurations`)."""
    T, mount, q0 = problem.T_wc_desired, problem.mount, problem.q_initial
    seen: list[Array] = []
    for make in (
        lambda: reach_pose(mount, q0, T.R, T.t),
        lambda: inverse_kinematics(mount, T, prefer=q0),
        lambda: inverse_kinematics(mount, T),
    ):
        q = make()
        if q is not None and all(np.abs(q - other).max() > 1e-6 for other in seen):
            seen.append(q)
            yield q
    yield None


def _infeasible(problem: PlanningProblem, i: int, count: int, sigma: float, what: str) -> InfeasibleError:
    margin = problem.mount.joint_margin_rad
    return InfeasibleError(
        f"no arm configuration at waypoint {i} of {count} (progress {sigma:.3f}): {what} with every "
        f"joint {margin:g} rad inside its limits; the visibility and joints constraints cannot hold "
        "together: move the arm's base, lower robot.joint_margin_rad or change the poses",
        waypoint=i,
        groups=("visibility", "joints"),
    )
