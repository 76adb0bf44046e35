"""Position-based visual servoing: the camera on the straight line to the desired pose, from the
pose estimated in each image (:func:`vsplan.servo.pbvs_velocity`)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from vsplan.controllers.base import ControlInput, ControllerSpec, ControlSetup
from vsplan.servo import pbvs_velocity

__all__ = ["PBVS", "SPEC"]


class PBVS:
    """``v = -lambda_ [R^T t, u theta]`` of the current camera in the desired camera's frame."""

    def __init__(self, setup: ControlSetup) -> None:
        self.gain, self.T_co_star = setup.servo.gain, setup.T_co_star

    def velocity(self, inp: ControlInput) -> NDArray[np.float64]:
        return pbvs_velocity(self.T_co_star @ inp.T_co.inverse(), self.gain)

    def stats(self) -> dict[str, float | int]:
        return {}


#: ``pbvs`` (registered in vsplan's pyproject.toml).
SPEC = ControllerSpec(PBVS, None, False, "classic PBVS: the straight line to the desired pose")
