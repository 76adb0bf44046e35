"""An arm carrying the camera: where its base stands, how the camera sits on the flange.

Frames: ``w`` world, ``b`` the arm's base, ``f`` the flange, ``c`` the camera (OpenCV axes, see
:mod:`vsplan.camera`). ``T_wc(q) = T_wb T_bf(q) T_fc``, where ``T_fc`` is the hand-eye transform
(the camera centre and axes in the flange frame).

The camera Jacobian ``J_wc(q)`` (6, n) maps joint velocities to the camera centre's linear
velocity and the camera's angular velocity, both in the world frame:
``[v_w; w_w] = J_wc dq``. :meth:`ArmMount.twist_jacobian` gives the same in the camera frame,
the frame of the controllers' twists (:mod:`vsplan.servo`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vsplan.poses import Pose
from vsplan.robot.arm import SerialArm

__all__ = ["ArmMount"]

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class ArmMount:
    """``arm`` standing at ``T_wb``, carrying the camera at ``T_fc``; the plan keeps every joint
    ``joint_margin_rad`` inside its limits."""

    arm: SerialArm
    T_wb: Pose
    T_fc: Pose
    joint_margin_rad: float = 0.05

    @property
    def q_lower(self) -> Array:
        """The joint range the plan keeps [rad] (n,): the limits, ``joint_margin_rad`` inside."""
        return self.arm.q_min + self.joint_margin_rad

    @property
    def q_upper(self) -> Array:
        return self.arm.q_max - self.joint_margin_rad

    def with_margin(self, joint_margin_rad: float) -> ArmMount:
        """The same mount with another joint margin (0: the hard limits)."""
        return replace(self, joint_margin_rad=joint_margin_rad)

    def anchored(self, q: ArrayLike, T_wc: Pose) -> ArmMount:
        """The same mount with its base moved so that ``camera_pose(q) == T_wc``: the base in the
        frame of a camera pose estimated from an image (where the arm's joints ``q`` are known
        and its kinematics exact, but the camera's pose relative to the target is not)."""
        return replace(self, T_wb=T_wc @ self.camera_pose(q).inverse() @ self.T_wb)

    def camera_pose(self, q: ArrayLike) -> Pose:
        """``T_wc(q)``."""
        T = self.arm.flange(q)
        return self.T_wb @ Pose(T[:3, :3], T[:3, 3]) @ self.T_fc

    def camera_jacobian(self, q: ArrayLike) -> tuple[Pose, Array]:
        """``T_wc(q)`` and ``J_wc(q)`` (6, n), world frame (see the module docstring)."""
        T, J = self.arm.point_jacobian(q, self.T_fc.t)
        T_wc = self.T_wb @ Pose(T[:3, :3] @ self.T_fc.R, T[:3, 3])
        R_wb = self.T_wb.R
        return T_wc, np.vstack([R_wb @ J[:3], R_wb @ J[3:]])

    def twist_jacobian(self, q: ArrayLike) -> tuple[Pose, Array]:
        """``T_wc(q)`` and the Jacobian (6, n) of the camera twist in the camera frame."""
        T_wc, J = self.camera_jacobian(q)
        R_cw = T_wc.R.T
        return T_wc, np.vstack([R_cw @ J[:3], R_cw @ J[3:]])
