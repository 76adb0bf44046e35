"""An arm carrying the eye camera: joint servos, MuJoCo's dynamics, and differential IK by mink.

Control period (``dt``), for a camera twist ``v`` (camera frame, OpenCV axes, [m/s, rad/s]):

1. Differential IK at the joint reference ``q_ref`` (the commanded configuration, as a
   velocity-controlled arm integrates its commands): the joint step ``dq`` of mink's QP
   (:func:`mink.build_ik`) with a :class:`mink.FrameTask` on the camera frame (the site
   ``eye_site``) whose target is the reference's camera pose moved by ``exp(v dt)``, a light
   :class:`mink.PostureTask` for the redundant joint (toward the plan's configuration at the
   current progress when the plan has configurations, a share ``POSTURE_GAIN`` of the way per
   period, with weight ``POSTURE_COST`` while the path runs and ``HOLD_COST`` once it is over;
   otherwise toward the reference itself, ``HOLD_COST``,
   which only damps the joint motion: a posture the camera's goal does not share would leave a
   steady error), and the limits
   :class:`mink.ConfigurationLimit` (the joint range, ``IK_LIMIT_MARGIN_RAD`` inside, approached
   at ``IK_LIMIT_GAIN``) and
   :class:`mink.VelocityLimit` (the arm's speed limits).
   The QP is solved by vsplan's ProxSuite wrapper with verified settings and a KKT check
   (:class:`vsplan.qp.dense.DenseQP`) rather than through qpsolvers with ProxQP's
   defaults, which reported a false ``PRIMAL_INFEASIBLE`` on feasible IK steps (see
   :mod:`vsplan.qp`); ``tests/test_arm.py`` compares its steps with DAQP's.
2. The joint reference integrates the step, ``q_ref <- q_ref + dq``, ``dq_ref = dq / dt``; the
   servos of ``models/panda.xml`` apply ``tau = kp (q_ref - q) + kv (dq_ref - dq)`` (limited
   to the joint torques) and MuJoCo integrates the arm with gravity (compensated, as Franka's
   controller does) over ``scene.substeps`` physics steps.

The camera pose is read from MuJoCo (``cam_xpos``, ``cam_xmat``, brought up to date with
``mj_forward`` after the last substep): the camera moves because the arm moved, by whatever the
dynamics made of the command.
"""

from __future__ import annotations

import mink
import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from vsplan.errors import InfeasibleError, InputError, SolverError
from vsplan.poses import Pose, exp_se3
from vsplan.qp.dense import DenseQP, QPData
from vsplan.robot.ik import inverse_kinematics, reach_pose
from vsplan.scenario import arm_mount
from vsplan.settings.robot import RobotSettings
from vsplan_sim.scene import ARM_PREFIX, EYE, EYE_SITE, FLIP, Scene

__all__ = ["IK_LIMIT_MARGIN_RAD", "ArmRig"]

Array = NDArray[np.float64]

#: The differential IK keeps the joint reference this far inside the limits [rad], and lets it
#: approach a limit by at most this fraction of the distance left per control period (mink's
#: ConfigurationLimit gain): the servos lag the reference, and with 0.01 rad and mink's default
#: 0.95 a joint driven hard into its limit overshot it by 3 mrad; with these it stops 12 mrad
#: inside (tests/test_arm.py drives each direction into a limit).
IK_LIMIT_MARGIN_RAD, IK_LIMIT_GAIN = 0.02, 0.5
#: Weights of the camera frame task (position [1/m], orientation [1/rad]) and of the posture task:
#: toward the plan's configurations ``POSTURE_COST``, toward the reference itself (damping only)
#: ``HOLD_COST``. With 1e-3 toward the plan too, the redundant joints drifted from the plan's
#: configurations along the closed loop's path: on random_panda_s1_001 joint 4 came within 0.019 rad
#: of its limit (the plan keeps 0.05), the IK's limit bound for 12 periods, the tracking error rose
#: to 27 px and a feature to 18.8 px from the border, in some runs and not in others (the
#: last bits of the plan's QPs decided it, see README); with 1e-2 it keeps 0.043 rad and 29.5 px
#: in every run, and of the 34 arm episodes of the built-ins and the first 30 random scenarios
#: no other true margin changed by more than 0.4 px (all converge either way). After the path's
#: end the posture weighs ``HOLD_COST`` again: with 1e-2 there, under a 5 % calibration error
#: none of 20 random arm episodes converged (feature errors of 0.25-4.8 px left, 19 with 1e-3).
POSITION_COST, ORIENTATION_COST, POSTURE_COST, HOLD_COST = 1.0, 0.3, 1e-2, 1e-3
#: The share of the posture error the IK removes per control period (mink's task gain; a time
#: constant of 45 ms at 10 ms). With mink's default 1, the whole error in one period, the
#: self-motion toward a joint-space plan's configurations (random_panda_s1_010, the wrist rolled
#: the long way) shook the arm at the goal into a growing oscillation (tracking error 20-45 px,
#: joint 1 at 1.2 rad/s) until a feature left the image; with 0.5 it had not converged (0.25 px
#: after 27 s); with 0.05 the redundant joints lagged the plan on random_panda_s1_022 until the
#: IK stopped a joint at its limit and a feature was lost. 0.2 converges on both.
POSTURE_GAIN = 0.2
#: Levenberg-Marquardt damping of the differential IK.
IK_DAMPING = 1e-8
#: KKT tolerance of the differential-IK step (relative; see :mod:`vsplan.qp.dense`).
IK_KKT_TOL = 1e-6


class ArmRig:
    """Moves the eye camera of ``scene`` in ``data`` by moving the arm (see the module docstring)."""

    def __init__(self, scene: Scene, data: mujoco.MjData, robot: RobotSettings) -> None:
        self.model, self.data, self.robot = scene.model, data, robot
        self.mount = arm_mount(robot)
        self.substeps = scene.substeps
        arm = self.mount.arm
        names = [ARM_PREFIX + name for name in arm.joint_names]
        self._qadr = np.array([self.model.joint(n).qposadr[0] for n in names])
        self._vadr = np.array([self.model.joint(n).dofadr[0] for n in names])
        self._position = np.array([self.model.actuator(f"{ARM_PREFIX}q{i + 1}").id for i in range(arm.dof)])
        self._velocity = np.array([self.model.actuator(f"{ARM_PREFIX}dq{i + 1}").id for i in range(arm.dof)])
        self._cam = int(self.model.camera(EYE).id)
        self.configuration = mink.Configuration(self.model)
        self.frame_task = mink.FrameTask(
            EYE_SITE, "site", position_cost=POSITION_COST, orientation_cost=ORIENTATION_COST
        )
        self.posture_task = mink.PostureTask(self.model, cost=HOLD_COST, gain=POSTURE_GAIN)
        self.limits = [
            mink.ConfigurationLimit(self.model, IK_LIMIT_GAIN, IK_LIMIT_MARGIN_RAD),
            mink.VelocityLimit(self.model, dict(zip(names, arm.dq_max, strict=True))),
        ]
        self.solver = DenseQP()
        self.q_ref = robot.q_initial.copy()
        self.posture: Array | None = None
        self.ik_failures = 0  # control periods in which the differential IK had no step

    @property
    def time(self) -> float:
        """MuJoCo's clock ``data.time`` [s]: 0 after placing, ``dt`` more after every move."""
        return float(self.data.time)

    def joints(self) -> Array:
        """The arm's joint positions [rad] (n,)."""
        return self.data.qpos[self._qadr].copy()

    def pose(self) -> Pose:
        """The eye camera's pose ``T_wc`` as MuJoCo computed it from the arm (OpenCV axes)."""
        R = self.data.cam_xmat[self._cam].reshape(3, 3) @ FLIP
        return Pose(R, self.data.cam_xpos[self._cam].copy())

    def commanded_pose(self) -> Pose:
        """The camera pose of the joint reference."""
        return self.mount.camera_pose(self.q_ref)

    def sensed_pose(self) -> Pose:
        """The camera pose ``T_wc`` the arm senses: its joint encoders through its kinematic model
        (the motion between two frames is what the camera really did, lag of the servos included)."""
        return self.mount.camera_pose(self.joints())

    def set_posture(self, q: ArrayLike, at_rest: bool = False) -> None:
        """The configuration the redundant joint is drawn to (the plan's, at the current
        progress), with ``POSTURE_COST``; ``at_rest``: the plan's last one, once its path is
        over, with ``HOLD_COST`` (the pose the features converge to is not quite the plan's
        under model error, and a heavier pull toward the plan's configuration leaves a steady
        feature error)."""
        self.posture = np.asarray(q, dtype=float)
        self.posture_task.set_cost(HOLD_COST if at_rest else POSTURE_COST)

    def place(self, T_wc: Pose) -> None:
        """Put the arm at rest in a configuration with the camera at ``T_wc`` (the initial
        configuration for the initial view, else the one nearest to the current joints)."""
        start = self.joints() if self.time > 0.0 else self.robot.q_initial
        q = reach_pose(self.mount.with_margin(0.0), start, T_wc.R, T_wc.t)
        if q is None:
            q = inverse_kinematics(self.mount.with_margin(0.0), T_wc)
        if q is None:
            raise InputError("camera pose", T_wc.t.tolist(), f"a pose the {self.mount.arm.name} can reach")
        self.set_joints(q)

    def set_joints(self, q: ArrayLike) -> None:
        """Put the arm at rest at ``q`` (n,) [rad] and update MuJoCo."""
        q = np.asarray(q, dtype=float)
        self.data.qpos[self._qadr] = q
        self.data.qvel[self._vadr] = 0.0
        self.q_ref = q.copy()
        self.data.ctrl[self._position] = q
        self.data.ctrl[self._velocity] = 0.0
        mujoco.mj_forward(self.model, self.data)

    def joint_step(self, v: ArrayLike, dt: float) -> Array:
        """The differential IK's joint step ``dq`` (n,) [rad] for the twist ``v`` held ``dt``."""
        full = self.data.qpos.copy()
        full[self._qadr] = self.q_ref
        self.configuration.update(full)
        T = self.configuration.get_transform_frame_to_world(EYE_SITE, "site")
        self.frame_task.set_target(T @ _se3(exp_se3(np.asarray(v, dtype=float) * dt)))
        full[self._qadr] = self.q_ref if self.posture is None else self.posture
        self.posture_task.set_target(full)
        problem = mink.build_ik(
            self.configuration, [self.frame_task, self.posture_task], dt, IK_DAMPING, self.limits
        )
        step = self.solver.solve(QPData.make(problem.P, problem.q, G=problem.G, h=problem.h), IK_KKT_TOL)
        return step[self._vadr]

    def move(self, v: ArrayLike, dt: float) -> None:
        """Hold the twist ``v`` (6,) [m/s, rad/s] for ``dt`` [s]: IK, servo references, physics."""
        try:
            dq = self.joint_step(v, dt)
        except (InfeasibleError, SolverError):  # no step within the limits: hold still this period
            self.ik_failures += 1
            dq = np.zeros(self.mount.arm.dof)
        self.q_ref = self.q_ref + dq
        self.data.ctrl[self._position] = self.q_ref
        self.data.ctrl[self._velocity] = dq / dt
        for _ in range(self.substeps):
            mujoco.mj_step(self.model, self.data)
        # mj_step leaves positions (cam_xpos, what the renderer draws) computed before its last
        # integration: bring them to the state the step ended in.
        mujoco.mj_forward(self.model, self.data)


def _se3(T: Pose) -> mink.SE3:
    return mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(T.R), T.t)
