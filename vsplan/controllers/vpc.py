"""``vpc``: visual predictive control (Allibert, Courtial and Chaumette 2010) with the field of
view as a constraint at every predicted step.

Prediction model: the exact pose propagation ("global model" of Allibert et al.). The target's
points, in the camera frame from the pose estimate (depths with ``faults.depth_error``), are
carried through ``N`` steps (``[vpc] horizon``) of ``tau = step_periods * servo.dt`` seconds in
each of which the camera holds the twist ``u_m``: camera ``m+1`` is camera ``m`` moved by
``exp(tau u_m)`` (as the loop moves it). Predicted features ``xy_k(U)`` (normalized) are corrected
by the model's present error ``d = xy_measured - xy_0`` (the internal-model structure of Allibert
et al.), so that the image constraints hold on the measured pixels.

Cost and constraints, in ``U = [u_0, ..., u_{N-1}]`` (6N,)::

    min  sum_k |xy_k(U) + d - xy_ref_k|^2 + r |U|^2 + q sum_m |u_m - u_{m-1}|^2
    s.t. A K (xy_k(U) + d) <= b - max(0, rho_k + BUFFER_PX - m)   (every step k = 1..N, point, border)
         |v_j| <= max_linear_speed, |w_j| <= max_angular_speed   (every step)
         D v_0 <= max_linear_speed, D w_0 <= max_angular_speed    (the first step)

The reference ``xy_ref_k`` is the image trajectory classic IBVS would give from the present
features (:func:`vsplan.controllers.ibvs.classic_twist`, ``L`` the mean of the current and
desired ones unless ``[servo] interaction`` says otherwise, saturated as the loop saturates),
rolled out through the same model over the horizon, one step per predicted step: unconstrained,
the answer is IBVS's motion, and the horizon's rows bend it only where a feature would leave.
Where IBVS itself stalls, so does ``vpc`` (``rotation180``: a half turn about the optical axis,
where IBVS retreats along the axis; the image error as the reference turned the camera there,
but stopped at its own stationary points elsewhere, and a switch between the two on IBVS's lack
of progress over the horizon brought those back); ``planned`` is the controller for it.
Tracking ``xy_star`` itself instead (the image error, as Allibert et al.) has stationary points
away from the goal (``L^T e = 0``: the camera stopped with 94 px of error in 7 of 32 varied
scenarios, no row binding), and over a horizon under speed limits the error falls fastest with
lateral translations that the camera takes back later (paths 1.8 times the straight line,
median, where IBVS's are 1.08). With ``r`` = ``effort_weight`` (1e-8: a weak direction of ``L``,
of a small planar target, is still corrected; at 1e-5 the camera stopped 0.3 px short of
converging), ``q`` = ``smoothness_weight`` (``u_{-1}``: the twist sent last period; without it
the answer jumps between corners of the speed box from one period to the next) and the rows of
:func:`vsplan.controllers.base.visibility_rows` (margin ``m``). A marker is a sphere of radius
``marker_radius_m``: where its image radius ``rho_k``
(:func:`vsplan.constraints.separation.image_radius`, at the predicted step) exceeds the margin,
the rows keep its whole image inside (near the target a marker grew wider than the margin and
was clipped at the border while its centre kept it). The box bounds each component, and the
first step's twist, the one the loop executes, also keeps the norms within the limits up to
13 % (``D``: the 26 unit directions of a cube's faces, edges and corners): without these rows
the optimum sat on the box's corners, all three components at the limit, and the loop's
saturation, which scales the twist down as a whole to the norms, turned it into a corner's
direction. Scaling down keeps the first step's image rows (the present features are inside, and
the rows are convex).
The image rows are soft, as ``cbf``'s (:func:`vsplan.controllers.base.soft_rows`, exact penalty
``rho delta``, ``rho`` = ``slack_weight``): a feature that cannot be kept inside the margin over
the horizon gives the least violation instead of no answer (counted: ``slack_steps``, with the
largest predicted violation [px]). The first predicted step, the one the loop executes
before it measures again, also keeps the margin under every model within the stated calibration
and depth uncertainty, to first order: ``A (uv + tau uv_dot_V(u_0)) <= b`` for the 32 vertex
models of :func:`vsplan.controllers.base.border_rate_rows` (as ``cbf``'s barrier); without them
the features slid up to 0.4 px past the margin along a border under 10 % of depth error.
It is solved by sequential QP (``iterations`` per control period; 1, the real-time iteration,
by default): ``xy_k`` is linearized around the previous period's solution shifted by one
period, with the exact Jacobian of the propagation::

    d xy_k / d u_m = L_k Ad(C_k^-1 C_{m+1}) tau J_r(tau u_m)    (m < k)

(``C_k`` the predicted camera ``k`` in camera 0's frame, ``L_k`` the interaction matrix there, ``Ad``
the adjoint of SE(3) on twists ``[v, w]``, ``J_r`` SE(3)'s right Jacobian, its series to fifth
order). The first twist ``u_0`` is applied. One ProxSuite QP
(:class:`vsplan.qp.dense.DenseQP`) of ``6 N + 1`` variables and ``4 N`` rows per point per
iteration and the first step's 52 speed rows, plus those of its model rows that bind (added as cuts,
:func:`vsplan.controllers.base.solve_with_cuts`), warm-started from the shifted solution.
"""

from __future__ import annotations

import itertools

import numpy as np
from numpy.typing import NDArray

from vsplan.constraints.separation import image_radius
from vsplan.controllers.base import (
    ControlInput,
    ControllerSpec,
    ControlSetup,
    margin_distances,
    model_vertices,
    online_margins,
    robust_rate_rows,
    soft_rows,
    solve_with_cuts,
    speed_limits,
    visibility_rows,
)
from vsplan.controllers.ibvs import classic_twist
from vsplan.qp.dense import DenseQP, QPData
from vsplan.servo import point_interaction, saturation_scale
from vsplan.settings.controllers import BUFFER_PX, VPCSettings

__all__ = ["SPEC", "VPC", "Prediction", "adjoint", "exp_twists", "predict"]

Array = NDArray[np.float64]

#: A slack below this (normalized rows, [m/s]-like) counts as none.
SLACK_TOL = 1e-6


def _skew(w: Array) -> Array:
    """Skew matrices (..., 3, 3) of vectors (..., 3)."""
    S = np.zeros((*w.shape[:-1], 3, 3))
    S[..., 0, 1], S[..., 0, 2], S[..., 1, 2] = -w[..., 2], w[..., 1], -w[..., 0]
    S[..., 1, 0], S[..., 2, 0], S[..., 2, 1] = w[..., 2], -w[..., 1], w[..., 0]
    return S


def adjoint(R: Array, t: Array) -> Array:
    """``Ad`` (..., 6, 6) of poses ``(R, t)`` (..., 3, 3), (..., 3) on twists ``[v, w]``: a twist
    in the moved frame expressed in the frame the pose is given in."""
    Ad = np.zeros((*R.shape[:-2], 6, 6))
    Ad[..., :3, :3] = Ad[..., 3:, 3:] = R
    Ad[..., :3, 3:] = _skew(t) @ R
    return Ad


def _ad(xi: Array) -> Array:
    """The small adjoints ``ad`` (..., 6, 6) of twists ``[v, w]`` (..., 6)."""
    a = np.zeros((*xi.shape[:-1], 6, 6))
    a[..., :3, :3] = a[..., 3:, 3:] = _skew(xi[..., 3:])
    a[..., :3, 3:] = _skew(xi[..., :3])
    return a


def _right_jacobian(xi: Array, order: int = 5) -> Array:
    """SE(3)'s right Jacobians (N, 6, 6) of twists ``xi`` (N, 6): ``sum_n (-ad xi)^n / (n+1)!``,
    to ``order`` (the first term left out is ``|xi|^(order+1) / (order+2)!``: 1e-12 for the
    steps of a prediction)."""
    minus_ad = -_ad(xi)
    term = np.broadcast_to(np.eye(6), minus_ad.shape)
    J = term.copy()
    for n in range(1, order + 1):
        term = term @ minus_ad / (n + 1)
        J = J + term
    return J


def exp_twists(xi: Array) -> tuple[Array, Array]:
    """``exp`` of body twists ``xi`` (N, 6), as :func:`vsplan.poses.exp_se3` for many at once:
    rotations (N, 3, 3) and translations (N, 3)."""
    theta = np.linalg.norm(xi[:, 3:], axis=1)
    small = theta < 1e-3
    th = np.where(small, 1.0, theta)
    t2 = theta**2
    a = np.where(small, 1.0 - t2 / 6.0, np.sin(th) / th)
    b = np.where(small, 0.5 - t2 / 24.0, (1.0 - np.cos(th)) / th**2)
    c = np.where(small, 1.0 / 6.0 - t2 / 120.0, (th - np.sin(th)) / th**3)
    K = _skew(xi[:, 3:])
    K2 = K @ K
    eye = np.eye(3)
    R = eye + a[:, None, None] * K + b[:, None, None] * K2
    V = eye + b[:, None, None] * K + c[:, None, None] * K2
    return R, np.einsum("nij,nj->ni", V, xi[:, :3])


class Prediction:
    """The predicted points ``P`` (N_steps, n, 3) [m] (camera frame) and features ``xy``
    (N_steps, n, 2) of camera-frame points ``P0`` (n, 3) under the twists ``U`` (N_steps, 6) held
    for ``tau`` [s] each, and the features' Jacobian ``J`` (N_steps, 2n, N_steps, 6):
    ``J[k, :, m]`` is ``d xy_{k+1} / d u_m``."""

    def __init__(self, P0: Array, U: Array, tau: float) -> None:
        steps = len(U)
        R_step, t_step = exp_twists(tau * U)
        R, t = np.empty((steps, 3, 3)), np.empty((steps, 3))  # C_{m+1}: camera m+1 in camera 0
        R_m, t_m = np.eye(3), np.zeros(3)
        for m in range(steps):
            t_m, R_m = t_m + R_m @ t_step[m], R_m @ R_step[m]
            R[m], t[m] = R_m, t_m
        P = np.einsum("kni,kij->knj", P0[None] - t[:, None], R)  # C_k^-1 P0, (steps, n, 3)
        self.P, self.xy = P, P[..., :2] / P[..., 2:3]
        R_inv = R.swapaxes(-1, -2)
        A = point_interaction(self.xy, P[..., 2]) @ adjoint(R_inv, -np.einsum("kij,kj->ki", R_inv, t))
        B = adjoint(R, t) @ (tau * _right_jacobian(tau * U))
        self.J = np.einsum("kij,mjl->kiml", A, B)
        self.J *= np.tril(np.ones((steps, steps)))[:, None, :, None]  # u_m moves steps k >= m only

    def __len__(self) -> int:
        return len(self.xy)


def predict(P0: Array, U: Array, tau: float) -> Prediction:
    """:class:`Prediction` of ``P0`` (n, 3) [m] under ``U`` (N, 6) [m/s, rad/s] held ``tau`` [s]."""
    return Prediction(np.asarray(P0, dtype=float), np.asarray(U, dtype=float), tau)


def _cube_directions() -> Array:
    """Unit directions (26, 3) of a cube's faces, edges and corners."""
    D = np.array([p for p in itertools.product((-1.0, 0.0, 1.0), repeat=3) if any(p)])
    return D / np.linalg.norm(D, axis=1, keepdims=True)


#: ``D x <= c`` along each of these directions keeps ``|x| <= c`` up to 13 %.
BALL_DIRECTIONS = _cube_directions()


def first_step_speed_rows(steps: int, max_linear: float, max_angular: float) -> tuple[Array, Array]:
    """``G [U, delta] <= h``: the first step's ``v`` and ``w`` within ``max_linear`` [m/s] and
    ``max_angular`` [rad/s] along every :data:`BALL_DIRECTIONS`; ``G`` (52, 6 steps + 1)."""
    n = len(BALL_DIRECTIONS)
    G = np.zeros((2 * n, 6 * steps + 1))
    G[:n, :3], G[n:, 3:6] = BALL_DIRECTIONS, BALL_DIRECTIONS
    return G, np.repeat([max_linear, max_angular], n)


class VPC:
    """Visual predictive control (see the module docstring)."""

    def __init__(self, setup: ControlSetup) -> None:
        self.setup, self.settings = setup, setup.settings
        servo, N = setup.servo, setup.settings.horizon
        self.tau = self.settings.step_periods * servo.dt
        self.margins = online_margins(setup, self.settings.margin_px)
        self.A, self.b = visibility_rows(setup.camera, *self.margins)
        self.xy_star = setup.camera.xy_from_uv(setup.uv_star)
        P_star = (1.0 + setup.depth_error) * setup.T_co_star.transform(setup.points_o)
        self.Z_star = P_star[:, 2]
        self.L_star = point_interaction(self.xy_star, self.Z_star)
        limits = np.tile(speed_limits(setup), N)
        self.lb, self.ub = np.append(-limits, 0.0), np.append(limits, np.inf)
        self.G_speed, self.h_speed = first_step_speed_rows(N, limits[:3].max(), limits[3:6].max())
        cam = setup.camera
        self.K2 = np.array([[cam.fx, cam.skew], [0.0, cam.fy]])
        self.solver = DenseQP()
        self.models = model_vertices(setup)
        self.U = np.zeros((N, 6))
        self.u_sent = np.zeros(6)  # the last twist returned: u_{-1} of the smoothness term
        D = np.eye(6 * N) - np.eye(6 * N, k=-6)  # (D U)_m = u_m - u_{m-1}, u_{-1} = 0
        self.DtD, self.Dt0 = D.T @ D, D.T[:, :6]
        self.slack_steps, self.max_slack = 0, 0.0

    def velocity(self, inp: ControlInput) -> Array:
        P0 = (1.0 + self.setup.depth_error) * inp.T_co.transform(self.setup.points_o)
        d = self.setup.camera.xy_from_uv(inp.uv) - P0[:, :2] / P0[:, 2:3]
        U, delta = self._shifted(), 0.0
        xy_ref = self.reference(P0, d)
        for _ in range(self.settings.iterations):
            x = self.solve(predict(P0, U, self.tau), U, d, xy_ref, inp.uv, inp.Z)
            U, delta = x[:-1].reshape(U.shape), float(x[-1])
        self.U = U
        if delta > SLACK_TOL:
            G_px, h_px = self._image_rows(predict(P0, U, self.tau), U, d)
            self.slack_steps += 1
            self.max_slack = max(self.max_slack, float((G_px @ U.ravel() - h_px).max()))
        self.u_sent = U[0].copy()
        return self.u_sent.copy()

    def reference(self, P0: Array, d: Array) -> Array:
        """``xy_ref`` (N, n, 2): the features classic IBVS would give over the horizon from the
        points ``P0`` (n, 3) [m] (camera frame, the model's) with the model's present error ``d``
        (n, 2), its twist saturated as the loop saturates it and held over each predicted step."""
        servo = self.setup.servo
        P, out = P0, np.empty((self.settings.horizon, len(P0), 2))
        for k in range(len(out)):
            xy = P[:, :2] / P[:, 2:3] + d
            u = classic_twist(servo, xy, P[:, 2], self.xy_star, self.Z_star, self.L_star)
            u = u / saturation_scale(u, servo.max_linear_speed, servo.max_angular_speed)
            R, t = exp_twists(self.tau * u[None])
            P = (P - t[0]) @ R[0]  # the points seen from the moved camera: R^T (P - t)
            out[k] = P[:, :2] / P[:, 2:3] + d
        return out

    def _shifted(self) -> Array:
        """The previous solution moved on by one control period (of ``step_periods`` per step)."""
        f = 1.0 / self.settings.step_periods
        U = self.U.copy()
        U[:-1] += f * (self.U[1:] - self.U[:-1])
        return U

    def problem(
        self, p: Prediction, U: Array, d: Array, xy_ref: Array, uv_now: Array, Z_now: Array
    ) -> tuple[Array, Array, Array, Array, Array]:
        """One sequential-QP iteration linearized at ``U`` (see the module docstring): the cost
        ``H`` (6N+1, 6N+1), ``c`` toward the reference ``xy_ref`` (N, n, 2); the soft rows of the
        horizon and the first step's speed rows ``G``, ``h``; and those of the first
        step under every model of the uncertainty, ``G_m``, ``h_m``, with their (point, border)
        index ``group`` (added as cuts by :meth:`solve`)."""
        steps, n = len(p), p.xy.shape[1]
        w = self.settings
        J = p.J.reshape(steps * 2 * n, steps * 6)
        e = (p.xy + d - xy_ref).ravel() - J @ U.ravel()  # residual = e + J U
        H = np.zeros((6 * steps + 1,) * 2)
        H[:-1, :-1] = J.T @ J + w.effort_weight * np.eye(6 * steps) + w.smoothness_weight * self.DtD
        c = np.append(J.T @ e - w.smoothness_weight * self.Dt0 @ self.u_sent, w.slack_weight)
        G, h = soft_rows(*self._image_rows(p, U, d))
        G, h = np.vstack([G, self.G_speed]), np.concatenate([h, self.h_speed])
        # the first step under every model of the stated uncertainty, to first order in tau
        rates, rhs, group = robust_rate_rows(
            self.setup.camera, self.models, self.A, self.b, uv_now, Z_now, self.ub[:6], 1.0 / self.tau
        )  # rate v <= h / tau: the same rows as tau rate v <= h once made unit normals
        G_m = np.zeros((len(rates), 6 * steps))
        G_m[:, :6] = rates
        return (H, c, G, h, *soft_rows(G_m, rhs), group)

    def solve(self, p: Prediction, U: Array, d: Array, xy_ref: Array, uv_now: Array, Z_now: Array) -> Array:
        """``[U, delta]`` of one iteration: the horizon's rows always, the models' as cuts."""
        H, c, G, h, G_m, h_m, group = self.problem(p, U, d, xy_ref, uv_now, Z_now)

        def qp(G_s: Array, h_s: Array) -> QPData:
            return QPData.make(
                H, c, G=np.vstack([G, G_s]), h=np.concatenate([h, h_s]), lb=self.lb, ub=self.ub
            )

        return solve_with_cuts(self.solver, qp, G_m, h_m, group, np.append(U.ravel(), 0.0))

    def _image_rows(self, p: Prediction, U: Array, d: Array) -> tuple[Array, Array]:
        """The field-of-view rows ``G U <= h`` [px] of every predicted step, linearized at ``U``:
        ``uv = K (xy + d) ~ uv(U) + K2 J (U' - U)``."""
        steps, n = len(p), p.xy.shape[1]
        uv = (p.xy + d) @ self.K2.T + np.array([self.setup.camera.cx, self.setup.camera.cy])
        Ju = np.einsum("ab,knbm->knam", self.K2, p.J.reshape(steps, n, 2, -1))  # (steps, n, 2, 6N)
        G = np.einsum("ra,knam->knrm", self.A, Ju).reshape(-1, 6 * steps)
        h = margin_distances(self.A, self.b, uv).reshape(steps, n, 4)
        m_u, m_v = self.margins  # a marker's image wider than the margin kept whole inside
        rho = image_radius(self.setup.camera, p.P, self.setup.marker_radius_m)
        h = h - np.maximum(0.0, rho[..., None] + BUFFER_PX - np.array([m_u, m_u, m_v, m_v]))
        return G, h.ravel() + G @ U.ravel()

    def stats(self) -> dict[str, float | int]:
        return {"slack_steps": self.slack_steps, "max_violation_px": self.max_slack}


#: ``vpc`` (registered in vsplan's pyproject.toml).
SPEC = ControllerSpec(VPC, None, False, "visual predictive control, field of view constrained", VPCSettings)
