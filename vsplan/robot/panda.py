"""The Franka Emika Panda, from Franka's published data (FCI documentation, "Robot and interface
specifications"): the modified-DH table, the flange 0.107 m along joint 7's z axis, the joint
position limits and the joint speed limits. ``models/panda.xml`` is the same arm in MJCF.
"""

from __future__ import annotations

import numpy as np

from vsplan.robot.arm import SerialArm

__all__ = ["PANDA", "ROBOT_MODELS"]

PANDA = SerialArm(
    name="panda",
    joint_names=tuple(f"joint{i}" for i in range(1, 8)),
    a=np.array([0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088]),
    d=np.array([0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0]),
    alpha=np.array([0.0, -np.pi / 2, np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2, np.pi / 2]),
    d_flange=0.107,
    q_min=np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]),
    q_max=np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]),
    dq_max=np.array([2.1750, 2.1750, 2.1750, 2.1750, 2.6100, 2.6100, 2.6100]),
    q_neutral=np.array([0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4]),
)

#: The arms a scenario's ``[robot] model`` may name ("free" is the free-flying camera).
ROBOT_MODELS: dict[str, SerialArm] = {"panda": PANDA}
