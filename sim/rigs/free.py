"""The camera rig: its pose in MuJoCo and its motion under a commanded twist.

The rig is kinematic: a mocap body of a model without degrees of freedom (nq = nv = 0), so no
dynamics are simulated. A twist ``v`` (camera frame, OpenCV axes, see :mod:`vsplan.servo`)
held for ``dt`` moves it by the exact exponential map, ``T_wc <- T_wc exp(v dt)``, written to
the mocap pose; then MuJoCo steps once (the model's time step is ``dt``), which advances
``data.time`` (:attr:`CameraRig.time`, the episode's clock) and updates the kinematics. The
camera pose is read back from MuJoCo (``cam_xpos``, ``cam_xmat``, computed by
``mj_step``/``mj_forward``; ``mj_kinematics`` alone leaves them stale).
"""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import ArrayLike

from vsplan.poses import Pose, exp_se3
from vsplan.rotations import from_quat_wxyz
from vsplan_sim.scene import EYE, FLIP, RIG, Scene, mujoco_quat

__all__ = ["FreeCameraRig"]


class FreeCameraRig:
    """Moves the eye camera of ``scene`` in ``data``."""

    def __init__(self, scene: Scene, data: mujoco.MjData) -> None:
        self.model, self.data = scene.model, data
        self._mocap = int(scene.model.body(RIG).mocapid[0])
        self._cam = int(scene.model.camera(EYE).id)

    @property
    def time(self) -> float:
        """MuJoCo's clock ``data.time`` [s]: 0 after placing, ``dt`` more after every move."""
        return float(self.data.time)

    def pose(self) -> Pose:
        """The eye camera's pose ``T_wc`` as MuJoCo computed it (OpenCV axes)."""
        R = self.data.cam_xmat[self._cam].reshape(3, 3) @ FLIP
        return Pose(R, self.data.cam_xpos[self._cam].copy())

    def commanded_pose(self) -> Pose:
        """The rig's mocap pose (OpenCV axes), the state the twist is integrated from."""
        R = from_quat_wxyz(self.data.mocap_quat[self._mocap]) @ FLIP
        return Pose(R, self.data.mocap_pos[self._mocap].copy())

    def place(self, T_wc: Pose) -> None:
        """Put the camera at ``T_wc`` (setting up a view, not a motion) and update MuJoCo."""
        self._write(T_wc)
        mujoco.mj_forward(self.model, self.data)

    def move(self, v: ArrayLike, dt: float) -> None:
        """Hold the twist ``v`` (6,) [m/s, rad/s] for ``dt`` [s]: integrate it and step MuJoCo."""
        self._write(self.commanded_pose() @ exp_se3(np.asarray(v, dtype=float) * dt))
        mujoco.mj_step(self.model, self.data)

    def _write(self, T_wc: Pose) -> None:
        self.data.mocap_pos[self._mocap] = T_wc.t
        self.data.mocap_quat[self._mocap] = mujoco_quat(T_wc.R)

    def sensed_pose(self) -> None:
        """The free camera has no motion sensors: the controller knows only the twist it sent."""
        return None

    def joints(self) -> None:
        """The free camera has no joints."""
        return None

    def set_posture(self, q: ArrayLike, at_rest: bool = False) -> None:
        """Nothing to do: the free camera has no joints."""
