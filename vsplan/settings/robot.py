"""The ``[robot]`` table of a scenario: what carries the camera.

Schema (all keys optional)::

    [robot]
    model = "panda"                  # "free" (default): the free-flying camera
    base_position = [0.0, 0.0, 0.0]  # the arm's base in the world [m]
    base_rotvec = [0.0, 0.0, 0.0]    # or base_rpy, base_quat_wxyz (default: identity)
    hand_eye_position = [0, 0, 0.05] # the camera centre in the flange frame [m]
    hand_eye_rotvec = [0, 0, 0]      # or hand_eye_rpy, hand_eye_quat_wxyz: the camera's (OpenCV)
                                     # axes in the flange frame (default: identity)
    q_initial = [...]                # the joints at the initial view [rad] (default: found by IK)
    joint_margin_rad = 0.05          # the plan keeps every joint this far inside its limits
    plan_joints = true               # false: plan as for a free camera, ignoring the joints

``[initial]`` and ``[desired]`` stay camera poses; a view the arm cannot reach with every joint
``joint_margin_rad`` inside its limits (or a ``q_initial`` that does not put the camera at the
initial pose to 1 mm and 1 mrad) is an :class:`~vsplan.errors.InputError` naming the view.
The arm itself (its chain, joint limits, reach) is checked after the tables are read
(:mod:`vsplan.scenario`), and :func:`vsplan.scenario.arm_mount` gives its kinematics.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vsplan.poses import Pose

__all__ = [
    "BASE_AT_ORIGIN",
    "DEFAULT_HAND_EYE",
    "DEFAULT_JOINT_MARGIN_RAD",
    "FREE_CAMERA",
    "ROBOT_KEYS",
    "RobotSettings",
]

Array = NDArray[np.float64]

DEFAULT_JOINT_MARGIN_RAD = 0.05
#: The camera 5 cm beyond the flange, its axes those of the flange (optical axis along its z).
DEFAULT_HAND_EYE = Pose(np.eye(3), np.array([0.0, 0.0, 0.05]))
#: The arm's base at the world's origin.
BASE_AT_ORIGIN = Pose(np.eye(3), np.zeros(3))
ROBOT_KEYS = (
    "model", "base_position", "base_rotvec", "base_rpy", "base_quat_wxyz", "hand_eye_position",
    "hand_eye_rotvec", "hand_eye_rpy", "hand_eye_quat_wxyz", "q_initial", "joint_margin_rad", "plan_joints",
)  # fmt: skip


@dataclass(frozen=True, eq=False)
class RobotSettings:
    """The parsed ``[robot]`` table; ``q_initial`` is the resolved initial configuration
    (given, or found by IK) of an arm, ``None`` for the free camera."""

    model: str = "free"
    T_wb: Pose = BASE_AT_ORIGIN
    T_fc: Pose = DEFAULT_HAND_EYE
    q_initial: Array | None = None
    joint_margin_rad: float = DEFAULT_JOINT_MARGIN_RAD
    plan_joints: bool = True

    @property
    def is_arm(self) -> bool:
        return self.model != "free"


#: The default rig: the free-flying camera.
FREE_CAMERA = RobotSettings()
