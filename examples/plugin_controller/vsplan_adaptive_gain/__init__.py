"""``adaptive_ibvs``: classic IBVS with ViSP's adaptive gain, as a vsplan controller plug-in.

The gain falls from ``gain_at_zero`` at zero error to ``gain_at_infinity`` for large errors
(ViSP's ``vpAdaptiveGain``): ``lambda(x) = (l0 - linf) exp(-slope x / (l0 - linf)) + linf``,
``x`` the largest ``|e|`` component in normalized image coordinates; a high gain near the goal
converges fast without a large twist far from it. Registered in ``pyproject.toml`` under the
entry points ``vsplan.controllers``; its settings are the scenario's ``[adaptive_ibvs]`` table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from vsplan.controllers import ControlInput, ControllerSpec, ControlSetup
from vsplan.controllers.ibvs import classic_twist

__all__ = ["SPEC", "AdaptiveGain", "AdaptiveIBVS", "adaptive_gain"]

Array = NDArray[np.float64]


def _positive(x: float) -> bool:
    return x > 0.0


#: Each field: checked positive, named with its unit in errors.
_GAIN = {"unit": "1/s", "check": _positive, "expected": "a positive gain [1/s]"}


@dataclass(frozen=True)
class AdaptiveGain:
    """The ``[adaptive_ibvs]`` table."""

    gain_at_zero: float = field(default=4.0, metadata={**_GAIN, "doc": "lambda(0), the gain at zero error"})
    gain_at_infinity: float = field(default=0.4, metadata={**_GAIN, "doc": "the gain for large errors"})
    slope_at_zero: float = field(default=30.0, metadata={**_GAIN, "doc": "-d lambda / d x at zero error"})


def adaptive_gain(x: float, g: AdaptiveGain) -> float:
    """``lambda(x)`` [1/s] for the largest error component ``x`` >= 0 (normalized units)."""
    span = g.gain_at_zero - g.gain_at_infinity
    if span <= 0.0:
        return g.gain_at_zero  # no fall: a constant gain
    return span * math.exp(-g.slope_at_zero * x / span) + g.gain_at_infinity


class AdaptiveIBVS:
    """Classic IBVS to the taught features with the gain :func:`adaptive_gain`."""

    def __init__(self, setup: ControlSetup) -> None:
        self.servo, self.camera, self.gain = setup.servo, setup.camera, setup.settings

    def velocity(self, inp: ControlInput) -> Array:
        xy, xy_star = self.camera.xy_from_uv(inp.uv), self.camera.xy_from_uv(inp.uv_s)
        lambda_ = adaptive_gain(float(np.abs(xy - xy_star).max()), self.gain)
        return classic_twist(replace(self.servo, gain=lambda_), xy, inp.Z, xy_star, inp.Z_s)

    def stats(self) -> dict[str, float | int]:
        return {}


SPEC = ControllerSpec(
    make=AdaptiveIBVS,
    plan=None,
    observer=False,
    description="classic IBVS with ViSP's adaptive gain (a plug-in)",
    settings=AdaptiveGain,
)
