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
is predicted, not where the features are; but a feature that slides along a border while
translation and rotation cancel in the model can cross it at the model error's rate, whatever
``h`` (a principal point off by 5 % alone moves a feature on the optical axis's row by 13 px/s
per rad/s of roll that the model does not see). So each condition holds for every model within
the stated uncertainties (``[constraints] calibration_uncertainty``, ``depth_uncertainty``): the
rate is computed under each of the 32 vertices of their box (the 16 of ``fx, fy, cx, cy``, times
the two depth extremes; :func:`vsplan.controllers.base.border_rate_rows`), one row each; without
them, 10 % of depth error took features to 10 px in 6 of 100 random scenarios.

The barrier rows are soft (:func:`vsplan.controllers.base.soft_rows`: unit normals, one shared
slack ``delta`` >= 0 with the exact linear penalty ``rho delta``, ``rho`` = ``[cbf]
slack_weight``): when no twist within the speed limits meets every barrier (a feature already
inside the margin, two borders pulling apart), the QP still has an answer, the one that
violates them least, and otherwise the slack is exactly 0. The periods that needed it are
counted (``slack_steps`` in the summary, with the largest barrier violation [px/s]). The box
on the components keeps the twist within the limits per axis; the loop's saturation then scales
it down as a whole, which keeps every barrier condition met (``c rows v <= c alpha h <= alpha h``
for ``0 < c <= 1`` and ``h >= 0``).

One ProxSuite QP of 7 variables per period (:class:`vsplan.qp.dense.DenseQP`) on at most
``128 N`` rows, those that a twist in the box can violate. When ``v_ibvs`` meets every barrier
it is the optimum and is returned without a solve; otherwise the rows go in as cuts, those
that bind first (:func:`vsplan.controllers.base.solve_with_cuts`), each QP warm-started from
the last answer.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from vsplan.controllers.base import (
    ControlInput,
    ControllerSpec,
    ControlSetup,
    model_vertices,
    online_margins,
    robust_rate_rows,
    soft_rows,
    solve_with_cuts,
    speed_limits,
    visibility_rows,
)
from vsplan.controllers.ibvs import ibvs_twist
from vsplan.qp.dense import DenseQP, QPData
from vsplan.servo import saturate
from vsplan.settings.controllers import CBFSettings

__all__ = ["CBF", "SPEC"]

Array = NDArray[np.float64]

#: A twist changed by less than this [m/s, rad/s] counts as unfiltered, a slack below it as none.
ACTIVE_TOL = 1e-6


class CBF:
    """The IBVS twist through the visibility safety filter (see the module docstring)."""

    def __init__(self, setup: ControlSetup) -> None:
        self.setup, self.settings = setup, setup.settings
        self.A, self.b = visibility_rows(setup.camera, *online_margins(setup, self.settings.margin_px))
        limits = speed_limits(setup)
        self.lb, self.ub = np.append(-limits, 0.0), np.append(limits, np.inf)
        self.H = np.diag([1.0] * 6 + [0.0])
        self.models = model_vertices(setup)
        self.solver = DenseQP()
        self.filtered = self.slack_steps = 0
        self.max_violation = 0.0

    def velocity(self, inp: ControlInput) -> Array:
        servo = self.setup.servo
        v_ibvs = ibvs_twist(servo, self.setup.camera, inp)
        v_ref = saturate(v_ibvs, servo.max_linear_speed, servo.max_angular_speed)
        rows, rhs, group = self.barrier(inp)
        if (rows @ v_ref <= rhs).all():  # the reference meets every barrier (or none can bind)
            return v_ref
        G, h = soft_rows(rows, rhs)
        c = np.append(-v_ref, self.settings.slack_weight)
        x = solve_with_cuts(
            self.solver, lambda G_s, h_s: self.qp(c, G_s, h_s), G, h, group, np.append(v_ref, 0.0)
        )
        v, delta = x[:6], float(x[6])
        self.filtered += bool(np.abs(v - v_ref).max() > ACTIVE_TOL)
        if delta > ACTIVE_TOL:
            self.slack_steps += 1
            self.max_violation = max(self.max_violation, float((rows @ v - rhs).max()))
        return v

    def barrier(self, inp: ControlInput) -> tuple[Array, Array, Array]:
        """The barrier conditions as rows (k, 6) [px/s per unit twist] and right-hand sides
        ``alpha h_ib`` [px/s], ``rows v <= rhs``: the rate ``a_b^T uv_dot`` of every point and
        border under each of the V models of the stated uncertainty
        (:func:`vsplan.controllers.base.border_rate_rows`; V = 1 without uncertainty), but for
        the rows that no twist within the speed box can violate
        (:func:`vsplan.controllers.base.robust_rate_rows`); and each row's (point, border) index."""
        return robust_rate_rows(
            self.setup.camera, self.models, self.A, self.b, inp.uv, inp.Z, self.ub[:6], self.settings.alpha
        )

    def qp(self, c: Array, G: Array, h: Array) -> QPData:
        """The filter's QP in ``[v, delta]`` with the (soft) rows ``G``, ``h``."""
        return QPData.make(self.H, c, G=G, h=h, lb=self.lb, ub=self.ub)

    def problem(self, inp: ControlInput, v_ref: Array) -> QPData:
        """The filter's whole QP (see the module docstring), every robust row included."""
        rows, rhs, _ = self.barrier(inp)
        return self.qp(np.append(-v_ref, self.settings.slack_weight), *soft_rows(rows, rhs))

    def stats(self) -> dict[str, float | int]:
        return {
            "filtered_steps": self.filtered,
            "slack_steps": self.slack_steps,
            "max_violation_px_s": self.max_violation,
        }


#: ``cbf`` (registered in vsplan's pyproject.toml).
SPEC = ControllerSpec(CBF, None, False, "IBVS behind a field-of-view barrier filter", CBFSettings)
