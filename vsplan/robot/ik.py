"""Arm configurations for camera poses: exact inverse kinematics and the joint-aware waypoint step.

Both iterate on the linearization of the camera pose in the joints around the current iterate
``q`` (:meth:`vsplan.robot.ArmMount.camera_jacobian`): the position ``p(q + dq) ~ p + J_p dq``
and the rotation ``R(q + dq) ~ exp([J_w dq]x) R(q)``, both in the world frame. The rotation error
toward a target ``R*`` is ``e_R = log(R* R(q)^T)`` (world frame), the position error
``e_p = t* - p(q)``.

- :func:`reach_pose`: the configuration that puts the camera exactly at a pose, by damped
  least-norm steps ``dq = J^T (J J^T + mu I)^-1 [e_p; e_R]`` from a start (the previous
  waypoint's configuration), so that the redundant joint moves as little as possible (or, for
  its first steps, toward a given posture in the null space). Fails (``None``) when it does
  not converge or ends outside the joint range; :func:`reach_pose_in_range` then tries
  box-constrained Levenberg-Marquardt steps that never leave it.
- :func:`joint_aware_step`: the paper's projection (eq. 12) with the arm: the camera keeps the
  waypoint's rotation, its centre is as close as possible to the straight-line position ``t_hat``
  subject to the visibility, depth and workspace rows ``G t <= h``, and the joints stay in
  ``[q_lower, q_upper]``. Sequential QP on ``dq`` (ProxSuite, :class:`vsplan.qp.dense.
  DenseQP`)::

      min  1/2 |p + J_p dq - t_hat|^2 + 1/2 mu |dq|^2
      s.t. J_w dq = e_R,   G (p + J_p dq) <= h,   max(q_lower - q, -trust) <= dq <= min(q_upper - q, trust)

  with a backtracking line search on an exact-penalty merit (cost plus ``PENALTY`` times the
  rotation error and the rows' violations; full steps can cycle near singular wrists), and, if
  that does not converge, adaptive damping with a second-order correction, until
  ``|dq| < STEP_TOL``. At that fixed point the damping term vanishes, so the answer is the
  exact optimum of the nonlinear problem (a KKT point): where the joints do not bind it is the
  same position as the visibility QP's.
- :func:`inverse_kinematics`: a view's configuration found from several starts (the arm's
  neutral configuration first, then seeded random ones in the joint range) by a box-constrained
  Gauss-Newton iteration on the pose error; of the distinct solutions found, the one nearest
  to a given configuration (the neutral one by default).
- :func:`nearest_reachable`, :func:`within_reach`: where no configuration reaches a pose (one
  estimated from an image can lie beyond the arm's reach), the nearest pose one does, by the
  same iteration from the same starts, kept where it stops.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vsplan.constraints import LinearRows
from vsplan.errors import InfeasibleError, SolverError
from vsplan.poses import Pose
from vsplan.qp.dense import DenseQP, QPData
from vsplan.robot.mount import ArmMount
from vsplan.rotations import log_so3

__all__ = [
    "POSE_CHECK_TOL",
    "beyond_reach",
    "inverse_kinematics",
    "joint_aware_step",
    "nearest_reachable",
    "pose_error",
    "reach_pose",
    "reach_pose_in_range",
    "within_reach",
]

Array = NDArray[np.float64]

#: An iteration has converged when its step is below this [rad] (infinity norm): the joint-space
#: QPs are solved to about 1e-9 rad where a wrist is near singular, and steps of that size can
#: alternate at the fixed point.
STEP_TOL = 1e-8
#: A configuration reaches a pose when the camera is within these of it [m], [rad].
POSITION_TOL, ROTATION_TOL = 1e-9, 1e-9
#: A given configuration matches a view when the camera is within these of it [m], [rad].
POSE_CHECK_TOL = (1e-3, 1e-3)
#: Steps of :func:`reach_pose` that also move toward a posture in the null space.
POSTURE_ITERATIONS = 2
#: Damping of the least-norm steps' pseudo-inverse [m^2] (only against exact singularity).
PINV_DAMPING = 1e-12
#: Initial damping of the joint-aware SQP's steps [m^2 / rad^2] (Levenberg-Marquardt: a joint
#: step of 1 rad costs like 3 cm of position; divided by 10 after every full step, so that the
#: iteration converges fast); it vanishes at the converged point. Its iteration budget.
SQP_DAMPING, SQP_ITERATIONS = 1e-3, 100
#: The least damping: below it, steps along the arm's self-motion (where the cost is flat) grow
#: from roundoff and the iteration cycles.
MIN_DAMPING = 1e-6
#: KKT tolerance of the joint-aware SQP's steps (relative; the iteration checks its own fixed point).
STEP_KKT_TOL = 1e-6
#: Steps of the joint-aware SQP below this [rad] are taken in full (no line search).
LOCAL_STEP = 1e-4
#: Weight of the constraint violations in the merit of the joint-aware step [m^2 / rad, m].
PENALTY = 10.0
#: Largest step of a joint per iteration [rad].
TRUST = 0.3
MAX_ITERATIONS = 60
#: A box-constrained descent stops when its error changed by at most ``STALL_REL`` of it from
#: two steps before, at each of ``STALL_STEPS`` steps in a row: stuck at a joint limit (the
#: error equal to roundoff) or cycling between two configurations (the undamped steps of a pose
#: beyond reach), where it would run out its ``MAX_ITERATIONS``. Measured on 1902 descents of
#: arm plans and inverse kinematics: the 472 that converge changed by at least 5e-3 of their
#: error in every such window; of the others' 80848 steps, 49134 are saved.
STALL_STEPS, STALL_REL = 3, 1e-6
#: The nearest reachable pose of a pose beyond reach is that of joints this far inside the range [rad].
REACH_INSIDE_RAD = 1e-4
#: Starts of :func:`inverse_kinematics` besides the neutral configuration, and the number of
#: distinct solutions it compares.
IK_RANDOM_STARTS, IK_SOLUTIONS = 40, 6


def pose_error(mount: ArmMount, q: ArrayLike, T_wc: Pose) -> tuple[float, float]:
    """Position [m] and rotation [rad] error of the camera at ``q`` from ``T_wc``."""
    T = mount.camera_pose(q)
    return float(np.linalg.norm(T.t - T_wc.t)), float(np.linalg.norm(log_so3(T_wc.R @ T.R.T)))


def _errors(mount: ArmMount, q: Array, R: Array, t: Array) -> tuple[Array, Array, Array]:
    T, J = mount.camera_jacobian(q)
    return t - T.t, log_so3(R @ T.R.T), J


def reach_pose(
    mount: ArmMount, q0: ArrayLike, R: Array, t: Array, posture: ArrayLike | None = None
) -> Array | None:
    """The configuration near ``q0`` with the camera exactly at ``(R, t)`` and every joint in
    ``[q_lower, q_upper]``, or ``None`` (see the module docstring). With ``posture`` (n,), the
    first ``POSTURE_ITERATIONS`` steps also move the redundant joints toward it in the null
    space of the camera Jacobian (which leaves the pose as it is, to first order)."""
    q = np.array(q0, dtype=float)
    for k in range(MAX_ITERATIONS):
        e_p, e_R, J = _errors(mount, q, R, t)
        if (
            k >= POSTURE_ITERATIONS
            and np.linalg.norm(e_p) < POSITION_TOL
            and np.linalg.norm(e_R) < ROTATION_TOL
        ):
            return q if np.all(q >= mount.q_lower) and np.all(q <= mount.q_upper) else None
        J_pinv = J.T @ np.linalg.inv(J @ J.T + PINV_DAMPING * np.eye(6))
        dq = J_pinv @ np.concatenate([e_p, e_R])
        if posture is not None and k < POSTURE_ITERATIONS:
            dq += (posture - q) - J_pinv @ (J @ (posture - q))
        q = q + dq * min(1.0, TRUST / max(np.abs(dq).max(), 1e-300))
    return None


def joint_aware_step(
    mount: ArmMount, q0: ArrayLike, R: Array, t_hat: Array, rows: LinearRows, solver: DenseQP | None = None
) -> Array:
    """The configuration (n,) of the joint-aware projection of ``t_hat`` at rotation ``R`` under
    ``rows`` (unit-norm rows ``G t <= h``, (k, 3), (k,)), iterated from ``q0``; raises
    :class:`~vsplan.errors.InfeasibleError` when the linearized QP has no solution or the
    iteration does not converge.

    Two globalizations are tried in turn: a fixed damping with a line search, which converges
    on most waypoints, then an adaptive (Levenberg-Marquardt) damping with a second-order
    correction of each trial point back onto the rotation, for the valleys along the arm's
    self-motion where the first crawls (a step along the self-motion leaves the rotation at
    second order, and the merit would refuse it)."""
    solver = solver or DenseQP()
    for adaptive in (False, True):
        q = _sqp(mount, np.array(q0, dtype=float), R, t_hat, rows, solver, adaptive)
        if q is not None:
            return q
    raise InfeasibleError(
        f"the joint-aware projection did not converge in {SQP_ITERATIONS} iterations",
        waypoint=None,
        groups=(),
    )


def _sqp(
    mount: ArmMount, q: Array, R: Array, t_hat: Array, rows: LinearRows, solver: DenseQP, adaptive: bool
) -> Array | None:
    """The SQP of :func:`joint_aware_step` from ``q``; ``None`` when it does not converge."""
    n = len(q)
    merit = _merit(mount, R, t_hat, rows)
    mu = SQP_DAMPING
    for _ in range(SQP_ITERATIONS):
        e_p, e_R, J = _errors(mount, q, R, t_hat)
        Jp, Jw = J[:3], J[3:]
        p = t_hat - e_p
        qp = QPData.make(
            Jp.T @ Jp + mu * np.eye(n), -Jp.T @ e_p,
            A=Jw, b=e_R, G=rows.G @ Jp, h=rows.h - rows.G @ p,
            lb=np.maximum(mount.q_lower - q, -TRUST), ub=np.minimum(mount.q_upper - q, TRUST),
        )  # fmt: skip
        dq = solver.solve(qp, STEP_KKT_TOL)
        if np.abs(dq).max() < STEP_TOL:
            if np.linalg.norm(e_R) < ROTATION_TOL and rows.residual(p).max(initial=-np.inf) <= 1e-9:
                return q
            q = q + dq
            continue
        # Backtracking on the exact-penalty merit (a full step can cycle near a singularity);
        # close to the solution full steps converge, where the merit changes only by roundoff.
        now, alpha = merit(q), 1.0

        candidate = _trial(mount, q, dq, 1.0, R, adaptive)
        while np.abs(dq).max() > LOCAL_STEP and merit(candidate) >= now and alpha > 1e-6:
            alpha *= 0.5
            candidate = _trial(mount, q, dq, alpha, R, adaptive)
        if adaptive:
            mu = max(mu * 0.1, MIN_DAMPING) if alpha == 1.0 else min(mu * 10.0, 1e-1)
        q = candidate if np.abs(dq).max() > LOCAL_STEP else q + dq
    return None


def _trial(mount: ArmMount, q: Array, dq: Array, alpha: float, R: Array, corrected: bool) -> Array:
    """The trial point ``q + alpha dq``, moved back onto the rotation ``R`` when ``corrected``."""
    return _corrected(mount, q + alpha * dq, R) if corrected else q + alpha * dq


def _corrected(mount: ArmMount, q: Array, R: Array) -> Array:
    """``q`` moved back onto the rotation ``R`` by one least-norm step (inside the joint range)."""
    T, J = mount.camera_jacobian(q)
    Jw = J[3:]
    d = Jw.T @ np.linalg.solve(Jw @ Jw.T + 1e-12 * np.eye(3), log_so3(R @ T.R.T))
    return np.clip(q + d, mount.q_lower, mount.q_upper)


def _merit(mount: ArmMount, R: Array, t_hat: Array, rows: LinearRows):
    """The exact-penalty merit of :func:`joint_aware_step`: the cost plus ``PENALTY`` times the
    rotation error [rad] and the rows' violations [m]."""

    def merit(q: Array) -> float:
        T = mount.camera_pose(q)
        violation = np.maximum(rows.residual(T.t), 0.0).sum()
        return 0.5 * float(np.sum((T.t - t_hat) ** 2)) + PENALTY * (
            float(np.linalg.norm(log_so3(R @ T.R.T))) + float(violation)
        )

    return merit


def inverse_kinematics(
    mount: ArmMount, T_wc: Pose, starts: ArrayLike | None = None, *, prefer: ArrayLike | None = None
) -> Array | None:
    """A configuration in ``[q_lower, q_upper]`` that puts the camera at ``T_wc`` (to
    ``POSITION_TOL``, ``ROTATION_TOL``), tried from ``starts`` (k, n) (default: the neutral
    configuration, then ``IK_RANDOM_STARTS`` seeded random ones); ``None`` when none reaches it.

    Of the first ``IK_SOLUTIONS`` distinct solutions, the one nearest to ``prefer`` (n,)
    (default: the arm's neutral configuration, elbow up, as an operator would teach it)."""
    arm = mount.arm
    prefer = arm.q_neutral if prefer is None else np.asarray(prefer, dtype=float)
    if starts is None:
        rng = np.random.default_rng(0)
        random = rng.uniform(mount.q_lower, mount.q_upper, size=(IK_RANDOM_STARTS, arm.dof))
        starts = np.vstack([prefer, random])
    solver = DenseQP()
    found: list[Array] = []
    for q0 in np.atleast_2d(starts):
        q = _ik_from(mount, np.clip(q0, mount.q_lower, mount.q_upper), T_wc, solver)
        if q is not None and all(np.abs(q - other).max() > 1e-6 for other in found):
            found.append(q)
            if len(found) == IK_SOLUTIONS:
                break
    if not found:
        return None
    return min(found, key=lambda q: float(np.linalg.norm(q - prefer)))


def _ik_from(mount: ArmMount, q0: Array, T_wc: Pose, solver: DenseQP) -> Array | None:
    """Box-constrained Gauss-Newton on the pose error from ``q0``, polished by :func:`reach_pose`
    (or, where that leaves the joint range, by :func:`reach_pose_in_range`)."""
    q = _gauss_newton(mount, q0, T_wc.R, T_wc.t, solver, 1e-6)
    if q is None:
        return None
    polished = reach_pose(mount, q, T_wc.R, T_wc.t)
    return polished if polished is not None else reach_pose_in_range(mount, q, T_wc.R, T_wc.t, solver)


def reach_pose_in_range(
    mount: ArmMount, q0: ArrayLike, R: Array, t: Array, solver: DenseQP | None = None
) -> Array | None:
    """The configuration near ``q0`` with the camera exactly at ``(R, t)`` (to ``POSITION_TOL``,
    ``ROTATION_TOL``) found by box-constrained steps that never leave ``[q_lower, q_upper]`` (for
    a pose whose least-norm path from ``q0`` would cross a limit), or ``None``."""
    return _gauss_newton(mount, np.asarray(q0, dtype=float), R, t, solver or DenseQP(), POSITION_TOL)


def _gauss_newton(
    mount: ArmMount, q0: Array, R: Array, t: Array, solver: DenseQP, tol: float
) -> Array | None:
    """Box-constrained Levenberg-Marquardt on the pose error until it is below ``tol``."""
    q, size = _descend(mount, q0, R, t, solver, tol)
    return q if size < tol else None


def _descend(
    mount: ArmMount, q0: Array, R: Array, t: Array, solver: DenseQP, tol: float
) -> tuple[Array, float]:
    """Box-constrained Levenberg-Marquardt steps on the pose error ``|[e_p; e_R]|`` from ``q0``
    until it is below ``tol``, the steps stop (a bound, a local minimum, a failed step, a stalled
    or cycling error: ``STALL_STEPS``) or ``MAX_ITERATIONS`` pass: the configuration of least
    error met (the last one, where the error fell below ``tol``) and that error."""
    q, n = np.clip(q0, mount.q_lower, mount.q_upper), len(q0)
    sizes: list[float] = []
    best = (q, np.inf)
    for k in range(MAX_ITERATIONS):
        e_p, e_R, J = _errors(mount, q, R, t)
        e = np.concatenate([e_p, e_R])
        size = float(np.linalg.norm(e))
        sizes.append(size)
        best = (q, size) if size < best[1] else best
        if size < tol or k == MAX_ITERATIONS - 1 or _stalled(sizes):
            break
        qp = QPData.make(
            J.T @ J + min(1e-4, size) * np.eye(n), -J.T @ e,
            lb=np.maximum(mount.q_lower - q, -TRUST), ub=np.minimum(mount.q_upper - q, TRUST),
        )  # fmt: skip
        try:
            dq = solver.solve(qp, np.inf)
        except (InfeasibleError, SolverError):
            break
        if np.abs(dq).max() < 1e-12:
            break  # stuck at a bound or in a local minimum
        q = np.clip(q + dq, mount.q_lower, mount.q_upper)
    return best


def _stalled(sizes: list[float]) -> bool:
    """Whether each of the last ``STALL_STEPS`` errors is within ``STALL_REL`` of it of the error
    two steps before (see ``STALL_STEPS``)."""
    if len(sizes) < STALL_STEPS + 2:
        return False
    now, before = np.array(sizes[-STALL_STEPS:]), np.array(sizes[-STALL_STEPS - 2 : -2])
    return bool(np.all(np.abs(now - before) <= STALL_REL * now))


def within_reach(mount: ArmMount, q0: ArrayLike, T_wc: Pose) -> Pose:
    """``T_wc`` where a configuration in ``[q_lower, q_upper]`` reaches it (from ``q0``, or by
    :func:`inverse_kinematics`), else the nearest pose one does (:func:`nearest_reachable`)."""
    if (
        reach_pose(mount, q0, T_wc.R, T_wc.t) is not None
        or inverse_kinematics(mount, T_wc, prefer=q0) is not None
    ):
        return T_wc
    return nearest_reachable(mount, T_wc, q0)[1]


def nearest_reachable(mount: ArmMount, T_wc: Pose, prefer: ArrayLike) -> tuple[Array, Pose]:
    """The configuration in ``[q_lower, q_upper]`` whose camera pose is nearest to ``T_wc`` (the
    least ``|[e_p; e_R]|``, metres and radians alike; box-constrained Levenberg-Marquardt from
    ``prefer`` and the starts of :func:`inverse_kinematics`), and that pose: ``T_wc`` itself
    where it is reachable, else the nearest pose the arm reaches (a pose estimated from an
    image can lie beyond the arm's reach where the true one does not) with every joint at least
    ``REACH_INSIDE_RAD`` inside the range (the descent ends on a limit; a path planned to a pose
    reached only there would press that limit at its last waypoint)."""
    rng = np.random.default_rng(0)
    random = rng.uniform(mount.q_lower, mount.q_upper, size=(IK_RANDOM_STARTS, mount.arm.dof))
    solver = DenseQP()
    starts = np.vstack([np.asarray(prefer, dtype=float), mount.arm.q_neutral, random])
    q, size = min(
        (_descend(mount, q0, T_wc.R, T_wc.t, solver, POSITION_TOL) for q0 in starts), key=lambda r: r[1]
    )
    if size < POSITION_TOL:
        return q, T_wc
    q = np.clip(q, mount.q_lower + REACH_INSIDE_RAD, mount.q_upper - REACH_INSIDE_RAD)
    return q, mount.camera_pose(q)


def beyond_reach(
    mount: ArmMount, T_wc: Pose, prefer: ArrayLike
) -> tuple[float, float, tuple[str, ...], Pose]:
    """How far ``T_wc`` lies beyond what ``mount`` reaches with its joints in ``[q_lower,
    q_upper]``: the position [m] and rotation [rad] from the nearest pose it reaches
    (:func:`nearest_reachable` from ``prefer``), the joints at their range's end there (the
    ones that bind), and that pose."""
    q, near = nearest_reachable(mount, T_wc, prefer)
    inside = np.minimum(q - mount.q_lower, mount.q_upper - q)
    names = mount.arm.joint_names
    binding = tuple(n for n, d in zip(names, inside, strict=True) if d <= 2 * REACH_INSIDE_RAD)
    return (*pose_error(mount, q, T_wc), binding, near)
