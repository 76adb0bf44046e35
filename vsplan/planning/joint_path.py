"""The arm's path planned in joint space, where keeping every waypoint's rotation has no solution.

:mod:`vsplan.planning.joints` gives each waypoint of the visibility plan a configuration, one
after the other, the camera keeping the waypoint's rotation. Two kinds of arm scenarios defeat
that, and both need the rotation the joints can give instead of the geodesic's:

- the wrist: the geodesic rolls the camera the short way about its axis, and the last joint is
  at its limit that way; the desired view's configurations roll the long way round (joint 7
  spans 5.8 rad, not a full turn);
- the elbow or a wrist joint binding near the base or the edge of the workspace, where the
  camera can stay on course only by turning.

Here all the configurations ``q_k`` of the waypoints at progress ``sigma_k`` are sought at once:
``q_0`` is the arm's initial configuration, the last one any configuration of the desired view
(its pose an equality), the camera's rotation along the way whatever the joints give. Minimized::

    sum_k w_k |p(q_k) - t_hat_k|^2  +  JOINT_SMOOTHING sum_k w_k |q''_k|^2

(``t_hat_k`` the straight path's centre, ``q''`` the second difference in ``sigma``, ``w_k``
the progress a waypoint stands for, as in :mod:`vsplan.planning.path_qp`), subject at every waypoint to
the rows of the problem's constraints evaluated at the camera pose ``T_wc(q_k)`` (visibility
with the planning margins at ``sigma_k``, depth, workspace) and the joint range
``[q_lower, q_upper]``. Near an end the rows are allowed the straight pose's excess there (an
end view may sit inside the planning margin), falling to zero at ``problem.smoothing`` from it.

Sequential QP (ProxSuite, :class:`vsplan.qp.dense.DenseQP`): each iteration linearizes the rows
in the joints (a
point's camera coordinates ``X_c = R^T (M - t)`` move as ``dX_c = -v_c + [X_c]x w_c`` for the
camera twist ``[v_c; w_c] = J_c dq``, and the visibility and depth residuals are linear in
``X_c``), with one elastic slack per waypoint (penalized by ``SLACK_PENALTY`` per metre, not
weighted by progress: the QP always has a solution, and the iteration drives the slacks to
zero), a trust region on each joint set to twice the last accepted step, and a backtracking
line search on the exact-penalty merit. It starts from the joints interpolated linearly from
``q_0`` to a configuration of the desired view (the joint range is a box, so the start keeps
it), which is what lets the wrist roll the long way. The rows aim at ``ROW_BUFFER`` inside
their bounds; an iterate is feasible when they hold. It stops at a fixed point, or at the first
feasible iterate after which a step lowers the merit by less than ``SETTLE`` of it: the path is
feasible and near a local optimum, not the optimum to roundoff (the iteration crawls along the
arm's self-motion, where the cost is flat). Then the dense check between waypoints runs on
the camera path (centres on segments, the rotation geodesic between neighbouring waypoints'
rotations); each segment with a violating sample is split in halves (a waypoint inserted close
to another made the second difference, and so the iteration, stiff), and the new waypoints are
made feasible, until no sample violates (an :class:`~vsplan.errors.InfeasibleError` where a
violating segment is narrower than ``2 MIN_SEGMENT``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from vsplan.constraints import PointConstraint, stack_residuals
from vsplan.errors import InfeasibleError
from vsplan.planning.dense_check import segment_violations
from vsplan.planning.path_qp import second_difference
from vsplan.planning.problem import PlanningProblem
from vsplan.qp.dense import DenseQP, QPData
from vsplan.robot.ik import reach_pose
from vsplan.rotation_path import KeyedRotation
from vsplan.rotations import log_so3, skew

__all__ = ["JointPath", "joint_space_path"]

Array = NDArray[np.float64]

#: Weight of the joints' second derivative in the progress [m^2 / rad^2]: it settles the arm's
#: self-motion and the camera's free rotation; a path is still drawn toward the straight line.
JOINT_SMOOTHING = 1e-6
#: Weight of a waypoint's violation [per m] in the QP's elastic slack and in the merit.
SLACK_PENALTY = 1.0
#: Every row holds by this much at the answer [m], so that it holds after the last small step.
ROW_BUFFER = 1e-5
#: Largest change of a joint per iteration [rad], and the least before the iteration gives up.
TRUST, MIN_TRUST = 0.1, 1e-6
#: Rows whose residual is above this [m] enter the QP (a step moves the camera by less).
NEAR_ROW = -0.1
#: The iteration has converged when no joint moves more than this [rad] and no row is violated.
STEP_TOL = 1e-7
ITERATIONS = 300
#: A feasible iterate is kept once a step lowers the merit by less than this fraction.
SETTLE = 1e-2
#: Damping of the joint steps [m^2 / rad^2], against an exactly singular cost (negligible else).
DAMPING = 1e-9
MAX_REFINEMENT_ROUNDS = 20
#: A violating segment is not split below this much progress: the joints' second difference over
#: it enters the cost as ``1 / segment^3`` and the step QPs become too ill-conditioned to solve
#: (Hessians to 2e10 on ``random_panda_s6_000`` under a 5 % calibration error, whose path did
#: not clear the violation); the 8 joint-space plans of 46 arm scenarios tried split to 1.6e-3 at least.
MIN_SEGMENT = 1e-4
#: The first grid: a waypoint per this much of the largest joint's travel [rad] (8 to 40).
KNOT_TRAVEL = 0.15


@dataclass(frozen=True, eq=False)
class JointPath:
    """A joint-space path: progress ``sigma`` (M,), configurations ``q`` (M, n) [rad], the
    camera's rotations ``R`` (M, 3, 3) and centres ``t`` (M, 3) [m] there, and which waypoints
    the dense check ``inserted`` (M,)."""

    sigma: Array
    q: Array
    R: Array
    t: Array
    inserted: NDArray[np.bool_]

    @property
    def rotation(self) -> KeyedRotation:
        """The camera's rotation along the path: geodesic between neighbouring waypoints."""
        return KeyedRotation(self.sigma, self.R)


def joint_space_path(
    problem: PlanningProblem, goal: Array, start: tuple[Array, Array] | None = None
) -> JointPath:
    """The joint-space path (module docstring) of ``problem`` (with a ``mount`` and ``q_initial``),
    started from the joints interpolated to ``goal`` (n,), a configuration of the desired view,
    or from ``start``: waypoints' progress (M,) and configurations (M, n) (a path planned with
    other margins); its last configuration puts the camera at the desired pose exactly. Raises
    :class:`~vsplan.errors.InfeasibleError` when the iteration ends with a violated row."""
    if start is None:
        travel = np.abs(goal - problem.q_initial).max()
        sig = np.linspace(0.0, 1.0, int(np.clip(np.ceil(travel / KNOT_TRAVEL), 8, 40)) + 1)
        q = (1.0 - sig)[:, None] * problem.q_initial + sig[:, None] * goal
    else:
        sig, q = (np.array(a, dtype=float) for a in start)
    inserted = np.zeros(len(sig), dtype=bool)
    solver = DenseQP()
    for round_ in range(MAX_REFINEMENT_ROUNDS):
        q = _sqp(problem, sig, q, solver, settle=round_ == 0)
        path = _path(problem, sig, q, inserted)
        new = segment_violations(replace(problem, adapted_rotation=path.rotation), sig, path.R, path.t)
        if len(new) == 0:
            return path
        k = np.unique(np.searchsorted(sig, new) - 1)  # the violating segments: split in halves
        narrow = k[sig[k + 1] - sig[k] < 2.0 * MIN_SEGMENT]
        if len(narrow):
            raise InfeasibleError(
                f"the joint-space path kept a violation between waypoints less than {2 * MIN_SEGMENT:g} "
                f"of progress apart near progress {sig[narrow[0]]:.4f}: no path of these joints keeps "
                "the rows there",
                waypoint=int(narrow[0]),
                groups=("visibility", "joints"),
            )
        new, lam = 0.5 * (sig[k] + sig[k + 1]), 0.5
        order = np.argsort(np.concatenate([sig, new]), kind="stable")
        sig = np.concatenate([sig, new])[order]
        q = np.concatenate([q, (1.0 - lam) * q[k] + lam * q[k + 1]])[order]
        inserted = np.concatenate([inserted, np.ones(len(new), dtype=bool)])[order]
    raise InfeasibleError(
        f"the joint-space path kept a violation between waypoints after {MAX_REFINEMENT_ROUNDS} "
        "refinements; try a smaller planner.step",
        waypoint=None,
        groups=("visibility", "joints"),
    )


def _path(problem: PlanningProblem, sig: Array, q: Array, inserted: NDArray[np.bool_]) -> JointPath:
    """The path of configurations ``q``, its last one moved onto the desired pose exactly (a step
    of the size of the iteration's tolerance), its ends at the problem's poses."""
    T = problem.T_wc_desired
    end = reach_pose(problem.mount, q[-1], T.R, T.t)
    q = q.copy()
    q[-1] = q[-1] if end is None else end
    poses = [problem.mount.camera_pose(qk) for qk in q]
    R, t = np.array([P.R for P in poses]), np.array([P.t for P in poses])
    for i, P in ((0, problem.T_wc_initial), (-1, T)):
        R[i], t[i] = P.R, P.t
    return JointPath(sig, q, R, t, inserted)


@dataclass(frozen=True, eq=False)
class _Linear:
    """The problem linearized at configurations ``q`` (M, n): camera centres ``p`` (M, 3), world
    Jacobians ``J`` (M, 6, n), residuals ``r`` (M, m) [m] of every row, minus what a waypoint is
    allowed, and their gradients ``dr`` (M, m, n)."""

    p: Array
    R: Array
    J: Array
    r: Array
    dr: Array


def _linearized(problem: PlanningProblem, sig: Array, q: Array, allowed: Array) -> _Linear:
    mount, points = problem.mount, problem.points_w
    M, n = q.shape
    R, p, J = np.empty((M, 3, 3)), np.empty((M, 3)), np.empty((M, 6, n))
    for k in range(M):
        T, J[k] = mount.camera_jacobian(q[k])
        R[k], p[k] = T.R, T.t
    Jc = np.concatenate([np.swapaxes(R, 1, 2) @ J[:, :3], np.swapaxes(R, 1, 2) @ J[:, 3:]], axis=1)
    X = (points[None] - p[:, None]) @ R  # (M, N, 3)
    dX = -Jc[:, None, :3] + skew(X) @ Jc[:, None, 3:]  # (M, N, 3, n)
    rs, drs = [], []
    for c in problem.constraints(sig):
        if isinstance(c, PointConstraint):
            r = c.residual_camera(X)
            grad = np.stack([c.residual_camera(X + e) - r for e in np.eye(3)], axis=-1)  # (M, m, 3)
            point = np.arange(r.shape[1]) % len(points)
            drs.append(np.einsum("mrc,mrcn->mrn", grad, dX[:, point]))
        else:
            rows = c.rows(R)
            r = rows.residual(p)
            drs.append(rows.G @ J[:, :3])
        rs.append(r)
    return _Linear(p, R, J, np.concatenate(rs, axis=1) - allowed, np.concatenate(drs, axis=1))


def _allowed(problem: PlanningProblem, sig: Array) -> Array:
    """What each row may have at each waypoint (M, m) [m]: near an end, the straight pose's
    excess, weighted from 1 at the end to 0 at ``problem.smoothing`` from it; else ``-ROW_BUFFER``."""
    straight = problem.straight
    R, t = straight.rotation(sig), straight.position(sig)
    excess = np.maximum(stack_residuals(problem.constraints(sig), R, t), 0.0)
    near = np.maximum(0.0, 1.0 - np.minimum(sig, 1.0 - sig) / max(problem.smoothing, 1e-9))
    return near[:, None] * excess - ROW_BUFFER


def _merit(
    problem: PlanningProblem, t_hat: Array, q: Array, lin: _Linear, D: sp.csr_matrix, w: Array
) -> float:
    """The exact-penalty merit at ``q``: the cost, plus ``SLACK_PENALTY`` times every waypoint's
    largest violation [m] and the last camera pose's error [m + rad]."""
    T = problem.T_wc_desired
    e_end = np.linalg.norm(lin.p[-1] - T.t) + np.linalg.norm(log_so3(T.R @ lin.R[-1].T))
    smooth = D @ q
    return float(
        (w * ((lin.p - t_hat) ** 2).sum(axis=1)).sum()
        + JOINT_SMOOTHING * (w[1:-1] * (smooth**2).sum(axis=1)).sum()
        + SLACK_PENALTY * np.maximum(lin.r.max(axis=1), 0.0).sum()
        + SLACK_PENALTY * e_end
    )


def _sqp(problem: PlanningProblem, sig: Array, q: Array, solver: DenseQP, settle: bool) -> Array:
    """The SQP of the module docstring from ``q`` (M, n): the configurations at its fixed point,
    or at the first feasible iterate after which the merit falls by less than ``SETTLE`` (with
    ``settle``; otherwise at the first feasible one: after the first round, the waypoints the
    dense check adds need only be made feasible)."""
    M = len(q)
    allowed = _allowed(problem, sig)
    D = second_difference(sig)
    w = np.gradient(sig) if M > 2 else np.ones(M)
    t_hat = problem.straight.position(sig)
    trust = TRUST
    lin = _linearized(problem, sig, q, allowed)
    now = _merit(problem, t_hat, q, lin, D, w)
    for _ in range(ITERATIONS):
        dq = _step(problem, q, lin, D, w, t_hat, trust, solver)
        feasible = lin.r.max() <= ROW_BUFFER
        if feasible and (not settle or np.abs(dq).max() < STEP_TOL):
            return q
        alpha = 1.0
        while True:
            trial = q + alpha * dq
            trial_lin = _linearized(problem, sig, trial, allowed)
            value = _merit(problem, t_hat, trial, trial_lin, D, w)
            if value < now or np.abs(alpha * dq).max() < STEP_TOL:
                break
            alpha *= 0.5
        if value >= now:
            if feasible:
                return q
            trust *= 0.25
            if trust < MIN_TRUST:
                break
            continue
        settled = feasible and trial_lin.r.max() <= ROW_BUFFER and now - value < SETTLE * now
        q, lin, now = trial, trial_lin, value
        if settled:
            return q
        trust = min(TRUST, max(2.0 * alpha * np.abs(dq).max(), MIN_TRUST))  # what the model predicted well
    if lin.r.max() <= ROW_BUFFER:
        return q
    worst = int(np.argmax(lin.r.max(axis=1)))
    raise InfeasibleError(
        f"the joint-space path left waypoint {worst} of {M} (progress {sig[worst]:.3f}) "
        f"{lin.r[worst].max():.3g} m outside its rows",
        waypoint=worst,
        groups=("visibility", "joints"),
    )


def _step(
    problem: PlanningProblem,
    q: Array,
    lin: _Linear,
    D: sp.csr_matrix,
    w: Array,
    t_hat: Array,
    trust: float,
    solver: DenseQP,
) -> Array:
    """One SQP step ``dq`` (M, n) (``dq_0 = 0``): the QP of the module docstring linearized at ``q``."""
    mount = problem.mount
    M, n = q.shape
    F = M - 1  # the free waypoints 1..M-1
    nv = F * n
    Jp = lin.J[1:, :3]  # (F, 3, n)
    # Cost in dq (F n) and the slacks (F).
    H_pos = sp.block_diag([w[k] * Jp[k - 1].T @ Jp[k - 1] for k in range(1, M)], format="csc")
    g_pos = np.concatenate([w[k] * Jp[k - 1].T @ (lin.p[k] - t_hat[k]) for k in range(1, M)])
    Dk = sp.kron(D[:, 1:], sp.eye(n), format="csc")
    W = sp.diags(np.repeat(w[1:-1], n))
    H = H_pos + JOINT_SMOOTHING * (Dk.T @ W @ Dk) + DAMPING * sp.eye(nv)
    g = g_pos + JOINT_SMOOTHING * (Dk.T @ (W @ (D @ q).ravel()))
    H = sp.block_diag([H, 1e-6 * sp.eye(F)], format="csc")
    g = np.concatenate([g, np.full(F, SLACK_PENALTY)])
    # Rows near binding: r + dr dq - s <= 0.
    r, dr = lin.r[1:], lin.dr[1:]
    k_idx, i_idx = np.nonzero(r > NEAR_ROW)
    cols = (k_idx[:, None] * n + np.arange(n)).ravel()
    rows_G = sp.csr_matrix(
        (dr[k_idx, i_idx].ravel(), (np.repeat(np.arange(len(k_idx)), n), cols)), shape=(len(k_idx), nv)
    )
    rows_S = sp.csr_matrix((-np.ones(len(k_idx)), (np.arange(len(k_idx)), k_idx)), shape=(len(k_idx), F))
    G_rows = sp.hstack([rows_G, rows_S])
    u_rows = -r[k_idx, i_idx]
    # The joint box and the trust region, the slacks >= 0.
    lb = np.concatenate([np.maximum(mount.q_lower - q[1:], -trust).ravel(), np.zeros(F)])
    ub = np.concatenate([np.minimum(mount.q_upper - q[1:], trust).ravel(), np.full(F, np.inf)])
    # The desired pose at the last waypoint.
    T = problem.T_wc_desired
    e = np.concatenate([T.t - lin.p[-1], log_so3(T.R @ lin.R[-1].T)])
    A = np.zeros((6, nv + F))
    A[:, nv - n : nv] = lin.J[-1]
    x = solver.solve(
        QPData.make(H.toarray(), g, A=A, b=e, G=G_rows.toarray(), h=u_rows, lb=lb, ub=ub), np.inf
    )
    dq = np.zeros_like(q)
    dq[1:] = x[:nv].reshape(F, n)
    return dq
