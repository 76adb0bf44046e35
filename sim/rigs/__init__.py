"""Camera rigs: what carries the eye camera in MuJoCo, behind one interface (:class:`Rig`).

- :class:`FreeCameraRig` (:mod:`vsplan_sim.rigs.free`): the free-flying camera, a kinematic mocap body.
- :class:`ArmRig` (:mod:`vsplan_sim.rigs.panda`): an arm carrying the camera on its flange, its joints
  driven by servos and its dynamics integrated by MuJoCo; twists become joint velocities by a
  differential-IK QP with joint position and speed limits.

Both give the episode the same calls: place the camera at a pose (setting up a view), move it by
a twist for one control period, read the camera pose and the clock, the joints (``None``
for the free camera), the camera pose its own motion sensors give (an arm's encoders through its
kinematic model; ``None`` for the free camera, which has none: the controller knows only the
twists it sent), and the configuration toward which a redundant arm is drawn.
"""

from __future__ import annotations

from typing import Protocol

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from vsplan.poses import Pose
from vsplan.settings.records import Scenario
from vsplan_sim.rigs.free import FreeCameraRig
from vsplan_sim.rigs.panda import ArmRig
from vsplan_sim.scene import Scene

__all__ = ["ArmRig", "FreeCameraRig", "Rig", "make_rig"]


class Rig(Protocol):
    @property
    def time(self) -> float: ...

    def pose(self) -> Pose: ...

    def commanded_pose(self) -> Pose: ...

    def sensed_pose(self) -> Pose | None: ...

    def place(self, T_wc: Pose) -> None: ...

    def move(self, v: ArrayLike, dt: float) -> None: ...

    def joints(self) -> NDArray[np.float64] | None: ...

    def set_posture(self, q: ArrayLike, at_rest: bool = False) -> None: ...


def make_rig(scene: Scene, data: mujoco.MjData, scenario: Scenario) -> Rig:
    """The rig of ``scenario``'s ``[robot]`` in ``scene``."""
    if scenario.robot.is_arm:
        return ArmRig(scene, data, scenario.robot)
    return FreeCameraRig(scene, data)
