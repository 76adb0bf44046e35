"""The settings of the online visibility controllers: the ``[cbf]`` and ``[vpc]`` tables.

Both keep every feature ``margin_px`` from the border (default: the scenario's
``constraints.margin_px`` plus :data:`BUFFER_PX` plus three standard deviations of the pixel
noise, ``3 sensor.noise_px``: the same 20 px guarantee as the planner, with room for one
control period of model error and for a noisy detection). A slack keeps each QP feasible when
no twist can hold every constraint (a feature already inside the margin, or one the speed
limits cannot turn in time); its use is counted in the episode's summary.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["BUFFER_PX", "CBFSettings", "VPCSettings"]

#: Extra margin [px] over ``constraints.margin_px`` kept by ``cbf`` and ``vpc`` by default.
BUFFER_PX = 2.0


@dataclass(frozen=True)
class CBFSettings:
    """The ``[cbf]`` table (:mod:`vsplan.controllers.cbf`).

    Attributes:
        alpha: the barrier's rate [1/s]: the distance ``h`` of a feature to its margin may
            shrink at most as ``dh/dt >= -alpha h`` (so at most as ``exp(-alpha t)``): smaller is
            more cautious, the filter then slows the approach to a border from farther away.
        margin_px: the margin the barrier keeps [px]; ``None``: see the module docstring.
        slack_weight: the exact penalty ``rho`` on the slack of the barrier rows (a linear cost,
            per m/s by which the rows' unit normals are moved; see
            :func:`vsplan.controllers.base.soft_rows`): above the sum of the rows' multipliers,
            at most about the largest twist change, the slack is 0 whenever it can be.
    """

    alpha: float = 3.0
    margin_px: float | None = None
    slack_weight: float = 1e3


@dataclass(frozen=True)
class VPCSettings:
    """The ``[vpc]`` table (:mod:`vsplan.controllers.vpc`).

    Attributes:
        horizon: predicted steps ``N``.
        step_periods: control periods per predicted step (the twist is held over each step):
            the prediction covers ``horizon * step_periods * servo.dt`` seconds (default 0.5 s).
        effort_weight: cost of the twist [per (m/s)^2 and (rad/s)^2] against the predicted
            feature error (normalized coordinates, squared, summed over the horizon); small, so
            that a weak direction of the interaction matrix (a small planar target) is still
            corrected (at 1e-5 the camera stopped 0.3 px short of converging).
        iterations: sequential-QP iterations per control period (1: the real-time iteration,
            warm-started from the previous period's solution shifted by one period).
        margin_px: the margin kept at every predicted step [px]; ``None``: see the module docstring.
        slack_weight: the exact penalty on the slack of the image rows, as ``[cbf]``'s (the
            multipliers scale with the cost, whose gradient is at most about 1 here).
    """

    horizon: int = 10
    step_periods: int = 5
    effort_weight: float = 1e-8
    smoothness_weight: float = 1e-3
    iterations: int = 1
    margin_px: float | None = None
    slack_weight: float = 1e2
