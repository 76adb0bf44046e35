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

from vsplan.settings.schema import nonnegative, positive, positive_integer, setting

__all__ = ["BUFFER_PX", "CBFSettings", "VPCSettings"]

#: Extra margin [px] over ``constraints.margin_px`` kept by ``cbf`` and ``vpc`` by default.
BUFFER_PX = 2.0
#: The hard margin's default [px] (``constraints.margin_px``).
DEFAULT_MARGIN_PX = 20.0


def _online_margin() -> float | None:
    """The ``margin_px`` field of both tables: unset by default (see the module docstring)."""
    doc = f"margin kept; unset: margin + {BUFFER_PX:g} px + 3 noise_px"
    return setting(None, doc, unit="px", read=nonnegative("px"), example=DEFAULT_MARGIN_PX + BUFFER_PX)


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

    alpha: float = setting(3.0, "barrier rate: dh/dt >= -alpha h", unit="1/s", read=positive("1/s"))
    margin_px: float | None = _online_margin()
    slack_weight: float = setting(
        1e3, "exact penalty on the barrier rows' slack", unit="(m/s)^2 per (px/s)^2",
        read=positive("(m/s)^2 per (px/s)^2"),
    )  # fmt: skip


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

    horizon: int = setting(10, "predicted steps", read=positive_integer())
    step_periods: int = setting(5, "control periods per predicted step", read=positive_integer())
    effort_weight: float = setting(
        1e-8, "cost of the twist", unit="per (m/s)^2", read=positive("per (m/s)^2")
    )
    smoothness_weight: float = setting(
        1e-3, "cost of its change", unit="per (m/s)^2", read=nonnegative("per (m/s)^2")
    )
    iterations: int = setting(1, "sequential-QP iterations per period", read=positive_integer())
    margin_px: float | None = _online_margin()
    slack_weight: float = setting(
        1e2, "exact penalty on the image rows' slack", unit="per px^2", read=positive("per px^2")
    )
