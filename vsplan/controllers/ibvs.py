"""Image-based visual servoing: ``ibvs`` (to the taught features, as ViSP's ``vpServo``) and the
law with feed-forward that ``planned`` and ``straight`` use to track their trajectories.

``v = -lambda_ L+ (s - s_star(t)) + L_star+ ds_star/dt`` (:func:`vsplan.servo.ibvs_velocity`)
with ``L`` chosen by ``servo.interaction``; without a moving target (``duv_s`` is ``None``)
there is no feed-forward term.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from vsplan.camera import Camera
from vsplan.controllers.base import ControlInput, ControlSetup
from vsplan.servo import ibvs_velocity, interaction_matrix, point_interaction

__all__ = ["IBVS", "ibvs_twist"]

if TYPE_CHECKING:  # the scenario module reads the controllers' settings
    from vsplan.scenario import ServoSettings

Array = NDArray[np.float64]


def ibvs_twist(servo: ServoSettings, cam: Camera, inp: ControlInput) -> Array:
    """The IBVS twist (6,) for ``inp``'s features toward ``uv_s`` moving at ``duv_s``."""
    xy, xy_s = cam.xy_from_uv(inp.uv), cam.xy_from_uv(inp.uv_s)
    L_s = point_interaction(xy_s, inp.Z_s)
    L = interaction_matrix(servo.interaction, xy, inp.Z, xy_s, inp.Z_s, L_s)
    if inp.duv_s is None:
        return ibvs_velocity(xy.ravel(), xy_s.ravel(), L, servo.gain)
    ds = (cam.xy_from_uv(inp.uv_s + inp.duv_s) - xy_s).ravel()
    return ibvs_velocity(xy.ravel(), xy_s.ravel(), L, servo.gain, ds, L_s)


class IBVS:
    """IBVS toward the desired features of each period (see the module docstring)."""

    def __init__(self, setup: ControlSetup) -> None:
        self.servo, self.camera = setup.scenario.servo, setup.camera

    def velocity(self, inp: ControlInput) -> Array:
        return ibvs_twist(self.servo, self.camera, inp)

    def stats(self) -> dict[str, float | int]:
        return {}
