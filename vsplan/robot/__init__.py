"""Robot arms carrying the camera (eye-in-hand): kinematics, the mount, and joint-space planning.

Pure numpy (and ProxSuite for the joint QP): the arm's kinematics come from its published
modified-DH table, so the planner needs no simulator. :mod:`vsplan_sim.rigs.panda` builds the same arm
in MuJoCo from the same table and ``tests/test_robot.py`` checks the two agree.
"""

from vsplan.robot.arm import SerialArm, dh_transform
from vsplan.robot.mount import ArmMount
from vsplan.robot.panda import PANDA, ROBOT_MODELS

__all__ = ["PANDA", "ROBOT_MODELS", "ArmMount", "SerialArm", "dh_transform"]
