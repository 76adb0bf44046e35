"""``cbf``: IBVS behind a control-barrier-function safety filter on the field of view.

Every control period the IBVS twist ``v_ibvs`` (:mod:`vsplan.controllers.ibvs`, saturated to the
speed limits) is replaced by the nearest twist that keeps every feature inside the margin::

    min_v  1/2 |v - v_ibvs|^2
    s.t.   dh_ib/dt = -a_b^T K2 L_i v >= -alpha h_ib      (every point i, border b)
           |v_j| <= max_linear_speed (j = 1..3), |w_j| <= max_angular_speed

with ``h_ib = b_b - a_b^T uv_i`` [px] the distance of the measured feature ``uv_i`` to the margin
of border ``b`` (:func:`vsplan.controllers.base.visibility_rows`: ``h >= 0`` inside),
``K2 = [[fx, skew], [0, fy]]`` and ``L_i`` the point's interaction matrix at the current features
and the depths of the pose estimate: ``K2 L_i v`` is the feature's image velocity [px/s]. With
the exact model ``h`` then decays at most as ``exp(-alpha t)``: it never reaches 0. ``h`` is
measured in the image, so calibration and depth errors change only how well the image motion
is predicted, not where the features are (the buffer in the margin covers one period of that).

The barrier rows are soft (:func:`vsplan.controllers.base.soft_rows`: unit normals, one shared
slack ``delta`` >= 0 with the exact linear penalty ``rho delta``, ``rho`` = ``[cbf]
slack_weight``): when no twist within the speed limits meets every barrier (a feature already
inside the margin, two borders pulling apart), the QP still has an answer, the one that
violates them least, and otherwise the slack is exactly 0. The periods that needed it are
counted (``slack_steps`` in the summary, with the largest barrier violation [px/s]). The box on the components
keeps the twist within the limits per axis; the loop's saturation then scales it down as a whole,
which keeps every barrier condition (``h >= 0`` makes the right-hand side ``<= 0``).

One ProxSuite QP of 7 variables and ``4 N`` rows per period (:class:`vsplan.dense_qp.DenseQP`),
warm-started from the previous period's answer; when ``v_ibvs`` meets every barrier it is the
optimum and is returned without solving.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from vsplan.controllers.base import ControlInput, ControlSetup, online_margins, soft_rows, visibility_rows
from vsplan.controllers.ibvs import ibvs_twist
from vsplan.dense_qp import DenseQP, QPData
from vsplan.servo import point_interaction, saturate

__all__ = ["CBF", "image_jacobian"]

Array = NDArray[np.float64]

#: A twist changed by less than this [m/s, rad/s] counts as unfiltered, a slack below it as none.
ACTIVE_TOL = 1e-6


def image_jacobian(setup: ControlSetup, xy: Array, Z: Array) -> Array:
    """``K2 L`` (N, 2, 6): the image velocity [px/s] of each point per unit of twist."""
    cam = setup.camera
    L = point_interaction(xy, Z).reshape(-1, 2, 6)
    K2 = np.array([[cam.fx, cam.skew], [0.0, cam.fy]])
    return K2 @ L


class CBF:
    """The IBVS twist through the visibility safety filter (see the module docstring)."""

    def __init__(self, setup: ControlSetup) -> None:
        self.setup, self.settings = setup, setup.scenario.cbf
        servo = setup.scenario.servo
        self.A, self.b = visibility_rows(setup.camera, *online_margins(setup, self.settings.margin_px))
        limits = np.array([servo.max_linear_speed] * 3 + [servo.max_angular_speed] * 3)
        self.lb, self.ub = np.append(-limits, 0.0), np.append(limits, np.inf)
        self.H = np.diag([1.0] * 6 + [0.0])
        self.solver = DenseQP()
        self.x0: Array | None = None
        self.filtered = self.slack_steps = 0
        self.max_violation = 0.0

    def velocity(self, inp: ControlInput) -> Array:
        servo = self.setup.scenario.servo
        v_ibvs = ibvs_twist(servo, self.setup.camera, inp)
        v_ref = saturate(v_ibvs, servo.max_linear_speed, servo.max_angular_speed)
        rows, rhs = self.barrier(inp)
        if (rows @ v_ref <= rhs).all():  # the reference meets every barrier: it is the optimum
            self.x0 = np.append(v_ref, 0.0)
            return v_ref
        x = self.solver.solve(self.problem(inp, v_ref), x0=self.x0, z0=self.solver.z)
        self.x0 = x
        v, delta = x[:6], float(x[6])
        self.filtered += bool(np.abs(v - v_ref).max() > ACTIVE_TOL)
        if delta > ACTIVE_TOL:
            self.slack_steps += 1
            self.max_violation = max(self.max_violation, float((rows @ v - rhs).max()))
        return v

    def barrier(self, inp: ControlInput) -> tuple[Array, Array]:
        """The barrier conditions as rows ``a_b^T K2 L_i`` (4N, 6) [px/s per unit twist] and
        right-hand sides ``alpha h_ib`` (4N,) [px/s]: ``rows v <= rhs``."""
        J = image_jacobian(self.setup, self.setup.camera.xy_from_uv(inp.uv), inp.Z)  # (N, 2, 6)
        rows = np.einsum("bk,nkj->nbj", self.A, J).reshape(-1, 6)
        h = (self.b[None, :] - inp.uv @ self.A.T).ravel()  # (4N,) [px]
        return rows, self.settings.alpha * h

    def problem(self, inp: ControlInput, v_ref: Array) -> QPData:
        """The filter's QP (see the module docstring) in ``[v, delta]``, for ``inp``'s features."""
        G, h = soft_rows(*self.barrier(inp))
        c = np.append(-v_ref, self.settings.slack_weight)
        return QPData.make(self.H, c, G=G, h=h, lb=self.lb, ub=self.ub)

    def stats(self) -> dict[str, float | int]:
        return {
            "filtered_steps": self.filtered,
            "slack_steps": self.slack_steps,
            "max_violation_px_s": self.max_violation,
        }
