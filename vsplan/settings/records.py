"""The records of a scenario's tables (frozen dataclasses), their defaults and the keys each
table may hold. Lengths are in metres, angles in radians, pixels in px; poses in the world
frame. Read from files by :mod:`vsplan.settings.reader`; loaded by :mod:`vsplan.scenario`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vsplan.camera import Camera
from vsplan.errors import InputError
from vsplan.plugins import SENSOR_GROUP, names_of
from vsplan.poses import Pose
from vsplan.settings.controllers import DEFAULT_MARGIN_PX, CBFSettings, VPCSettings
from vsplan.settings.robot import FREE_CAMERA, ROBOT_KEYS, RobotSettings
from vsplan.settings.schema import (
    choice,
    count,
    fraction,
    how_many,
    intrinsic_fractions,
    nonnegative,
    number_in,
    positive,
    setting,
    triple,
)
from vsplan.target import AprilTag

__all__ = [
    "CONSTRAINT_KEYS",
    "DEFAULT_CALIBRATION_UNCERTAINTY",
    "DEFAULT_DEPTH_MIN_M",
    "DEFAULT_DEPTH_UNCERTAINTY",
    "DEFAULT_MARGIN_PX",
    "DEFAULT_METHOD",
    "DEFAULT_SEPARATION_PX",
    "DEFAULT_SMOOTHING",
    "DEFAULT_STEP",
    "DEFAULT_TIMING",
    "INTERACTION_TYPES",
    "MOVED_KEYS",
    "ORIENTATIONS",
    "PLANNER_KEYS",
    "PLANNER_METHODS",
    "PLANNER_ROTATIONS",
    "PLANNING_MARGIN_OFFSET_PX",
    "SENSOR_TYPES",
    "TABLE_KEYS",
    "TIMINGS",
    "TOP_LEVEL_KEYS",
    "ConstraintSettings",
    "FaultSettings",
    "PlannerSettings",
    "Scenario",
    "SensorSettings",
    "ServoSettings",
    "TaughtImage",
    "Teacher",
    "depth_error_bound",
    "marker_radius",
]

Array = NDArray[np.float64]

#: Default planning margin above the hard margin [px], see ConstraintSettings.
PLANNING_MARGIN_OFFSET_PX = 2.0
DEFAULT_DEPTH_MIN_M = 0.05
DEFAULT_STEP = 0.01
#: ``[servo] timing``: the time law of a planned trajectory (see vsplan.planning.timing).
TIMINGS = ("waypoints", "limits")
#: The time law of a scenario that sets none: as fast as the servo's limits allow (slowed where
#: the margins at full speed have no solution). The paper's quintic over the waypoints' time is
#: ``timing = "waypoints"`` (the ``paper`` built-in states it).
DEFAULT_TIMING = "limits"
#: ``[planner] method``: the paper's waypoint-by-waypoint projection, or the whole-path QP.
PLANNER_METHODS = ("waypoint", "path")
#: The planning method of a scenario that sets none: the whole-path QP (smooth, the margins kept
#: between waypoints too). The paper's, each waypoint projected on its own, is ``method =
#: "waypoint"`` (the ``paper`` built-in states it).
DEFAULT_METHOD = "path"
#: ``[planner] rotation``: the straight path's geodesic (the paper), or turned where a waypoint
#: has no feasible position for it (see vsplan.planning.adapt).
PLANNER_ROTATIONS = ("geodesic", "adapt")
#: Default ``[planner] smoothing`` of the whole-path QP [progress] (see vsplan.planning.path_qp).
DEFAULT_SMOOTHING = 0.05
#: Default relative uncertainties of the controller's calibration and depths, see ConstraintSettings.
DEFAULT_CALIBRATION_UNCERTAINTY = 0.05
DEFAULT_DEPTH_UNCERTAINTY = 0.10
#: The least gap between two markers' images the planner keeps [px] (:mod:`vsplan.planning.separation`).
DEFAULT_SEPARATION_PX = 4.0


def depth_error_bound(
    calibration: float, depth: float, field: str = "constraints.depth_uncertainty"
) -> float:
    """The largest relative error of the controller's depths for the stated ``calibration`` and
    ``depth`` uncertainties: its own and that of the pose estimates the depths come from, which a
    focal length off by ``d`` scales by up to ``d`` (PnP trades focal length for distance):
    ``(1 + depth) (1 + calibration) - 1``. :class:`InputError` (naming ``field``) when it reaches
    1: depths that may be off by 100 % or more can stall or reverse the feedback, and no margin
    covers that (see :mod:`vsplan.planning.uncertainty`)."""
    bound = (1.0 + depth) * (1.0 + calibration) - 1.0
    if bound >= 1.0:
        raise InputError(
            field,
            depth,
            f"(1 + depth_uncertainty) (1 + calibration_uncertainty) < 2: with calibration_uncertainty "
            f"= {calibration:g} the controller's depths may be off by {bound:.0%}, which stalls its "
            "feedback; lower either",
        )
    return bound


@dataclass(frozen=True)
class PlannerSettings:
    """The ``[planner]`` table, as read (:class:`Scenario` holds its values as ``step``,
    ``replan_period_s``, ``planner_method``, ``smoothing`` and ``planner_rotation``)."""

    step: float = setting(
        DEFAULT_STEP,
        "gamma of eq. (11): the straight path's step",
        read=number_in(lambda x: x > 0.0, "a positive step gamma"),
    )
    replan_period_s: float | None = setting(
        None, "replan in the loop this often; unset: never", unit="s", read=positive("s"), example=0.1
    )
    method: str = setting(
        DEFAULT_METHOD, "waypoint (the paper: each waypoint on its own) | path (one QP, smooth)",
        read=choice(PLANNER_METHODS),
    )  # fmt: skip
    smoothing: float = setting(
        DEFAULT_SMOOTHING, "method = path: the length a detour spreads over", unit="progress",
        read=number_in(lambda x: 0.0 < x <= 1.0, "a progress in (0, 1]"),
    )  # fmt: skip
    rotation: str = setting(
        PLANNER_ROTATIONS[0], "geodesic (the paper) | adapt: turned toward the target where needed",
        read=choice(PLANNER_ROTATIONS),
    )  # fmt: skip


@dataclass(frozen=True, eq=False)
class ConstraintSettings:
    """The ``[constraints]`` table.

    Attributes:
        margin_u_px, margin_v_px: margins ``m0``, ``n0`` of eq. (13)-(16) [px] that every feature
            keeps from the left/right and top/bottom borders (``margin_px`` sets both).
        planning_margin_u_px, planning_margin_v_px: the inner margin the planner enforces, so that
            the closed loop, which tracks the plan with some error, still holds the margin
            (``planning_margin_px`` sets both; default margin + 2 px, to which the planner adds,
            along the path, the tracking error that the uncertainties below can cause: see
            :mod:`vsplan.planning.uncertainty`).
        planning_margin_given: the scenario sets a planning margin: the planner then keeps
            exactly that one and adds nothing for the uncertainties.
        calibration_uncertainty: how far the controller's fx, fy, cx, cy may be from the real
            camera's, relative (0.05: 5 %), each on its own.
        depth_uncertainty: how far the depths the controller uses may be from the real ones,
            relative, each point on its own.
        depth_min_m: least depth of every point [m].
        workspace_min, workspace_max: optional box for the camera centre [m] (3,).
        separation_px: the least gap between the images of two markers along the plan [px]
            (less where an end view has less; see :mod:`vsplan.planning.separation`).
    """

    margin_u_px: float = DEFAULT_MARGIN_PX
    margin_v_px: float = DEFAULT_MARGIN_PX
    planning_margin_u_px: float = DEFAULT_MARGIN_PX + PLANNING_MARGIN_OFFSET_PX
    planning_margin_v_px: float = DEFAULT_MARGIN_PX + PLANNING_MARGIN_OFFSET_PX
    depth_min_m: float = DEFAULT_DEPTH_MIN_M
    workspace_min: Array | None = None
    workspace_max: Array | None = None
    planning_margin_given: bool = False
    calibration_uncertainty: float = DEFAULT_CALIBRATION_UNCERTAINTY
    depth_uncertainty: float = DEFAULT_DEPTH_UNCERTAINTY
    separation_px: float = DEFAULT_SEPARATION_PX

    @property
    def margin_px(self) -> float:
        """The smaller of the two margins [px]."""
        return min(self.margin_u_px, self.margin_v_px)

    @property
    def planning_margin_px(self) -> float:
        return min(self.planning_margin_u_px, self.planning_margin_v_px)


INTERACTION_TYPES = ("current", "desired", "mean")
#: The intrinsics ``faults.calibration_error`` puts off, in the order of its list.
INTRINSICS = ("fx", "fy", "cx", "cy")


@dataclass(frozen=True)
class ServoSettings:
    """The ``[servo]`` table: the closed loop (see :mod:`vsplan.servo`).

    Attributes:
        gain: ``lambda_`` of the control law [1/s].
        dt: control period and simulation time step [s].
        max_steps: step budget of an episode; ``None``: the trajectory's duration plus 15 s.
        convergence_px: the episode has converged when, after the trajectory's end, every
            feature, averaged over the last ``convergence_window`` frames, is within this distance
            of its final desired position [px]; with sensor noise of sigma px, within
            ``convergence_px + 3 sigma / sqrt(convergence_window)``, 3 standard deviations of that
            mean (see :func:`vsplan_sim.metrics.convergence_threshold_px`).
        convergence_window: frames averaged by the convergence test.
        interaction: the interaction matrix of the feedback: at the ``current`` features (depth
            from the pose estimate), at the ``desired`` ones (depth from the plan), or their
            ``mean``. ``None`` (unset): ``desired`` for the trajectory-tracking controllers
            (``planned``, ``straight``), ``mean`` for ``ibvs`` and ``cbf``
            (:func:`vsplan.controllers.ibvs.interaction_kind`).
        max_linear_speed, max_angular_speed: saturation of the twist [m/s], [rad/s]; the
            whole twist is scaled down, keeping its direction.
        waypoint_period_s: time between two waypoints of eq. (11) [s]: with ``timing =
            "waypoints"`` the trajectory lasts ``(||P_0|| / gamma) * waypoint_period_s`` (see
            :mod:`vsplan.planning.trajectory`).
        timing: the time law of a planned trajectory: ``waypoints`` (the quintic over the
            duration above, slowed where the camera would pass its speed limits) or ``limits``
            (as fast as the speed limits and the accelerations below allow on the path, from
            rest to rest; :mod:`vsplan.planning.timing`; slowed down where the margins for the
            uncertainties at full speed have no solution, :attr:`vsplan.planning.result.Plan.time_scale`).
        max_linear_acceleration, max_angular_acceleration: the camera's acceleration limits
            [m/s^2], [rad/s^2] of the ``limits`` time law.
        feature_filter_gain: the trajectory-tracking controllers (``planned``, ``straight``)
            use features filtered with the camera motion (commanded; an arm's sensed), corrected
            by this fraction of the detection each period (:class:`vsplan.servo.FeatureObserver`);
            1 uses the detections as they are. ``ibvs`` and ``pbvs`` never filter (the classic
            laws).
        feedback_damping: ``mu`` of the trajectory-tracking controllers' (``planned``,
            ``straight``) damped feedback [normalized units, those of the singular values of
            ``L``]: ``-lambda_ (L^T L + mu^2 I)^-1 L^T e`` instead of ``-lambda_ L+ e``
            (:func:`vsplan.servo.ibvs_velocity`). A direction of singular value ``sigma`` is then
            corrected at ``lambda_ sigma^2 / (sigma^2 + mu^2)`` instead of ``lambda_``: the
            directions the image barely sees, where the pseudo-inverse turns pixel noise into
            large twists. ``None`` (unset): 0.1 per px of ``[sensor] noise_px``
            (:func:`vsplan.controllers.ibvs.tracking_damping`); 0: the pseudo-inverse. ``ibvs``,
            ``pbvs`` and ``cbf`` are never damped (the classic laws).
    """

    gain: float = setting(4.0, "lambda_ of the control law", unit="1/s", read=positive("1/s"))
    dt: float = setting(0.01, "control period and simulation time step", unit="s", read=positive("s"))
    max_steps: int | None = setting(
        None,
        "step budget; unset: the trajectory's duration plus 15 s",
        read=how_many("steps"),
        example=3000,
    )
    convergence_px: float = setting(
        0.2,
        "converged within this of s_star",
        unit="px",
        read=positive("px"),
    )
    convergence_window: int = setting(25, "frames averaged by the convergence test", read=how_many("frames"))
    interaction: str | None = setting(
        None, "the feedback's L: current | desired | mean; unset: by controller",
        read=choice(INTERACTION_TYPES), example="desired",
    )  # fmt: skip
    max_linear_speed: float = setting(0.5, "twist saturation", unit="m/s", read=positive("m/s"))
    max_angular_speed: float = setting(1.0, "twist saturation", unit="rad/s", read=positive("rad/s"))
    waypoint_period_s: float = setting(
        0.04, "time between two waypoints of eq. (11), timing = waypoints", unit="s", read=positive("s")
    )
    timing: str = setting(
        DEFAULT_TIMING, "the planned trajectory's time law: limits | waypoints", read=choice(TIMINGS)
    )
    max_linear_acceleration: float = setting(
        1.0, "the camera's acceleration limit, timing = limits", unit="m/s^2", read=positive("m/s^2")
    )
    max_angular_acceleration: float = setting(
        2.0, "the camera's acceleration limit, timing = limits", unit="rad/s^2", read=positive("rad/s^2")
    )
    feature_filter_gain: float = setting(
        0.1, "planned, straight: share of a detection in the filtered features",
        read=number_in(lambda x: 0.0 < x <= 1.0, "a fraction in (0, 1] (1: no filter)"),
    )  # fmt: skip
    feedback_damping: float | None = setting(
        None, "planned, straight: damping mu; unset: 0.1 per px of noise",
        unit="normalized units", read=nonnegative("normalized units"), example=0.0,
    )  # fmt: skip


@dataclass(frozen=True)
class FaultSettings:
    """The ``[faults]`` table: what goes wrong in the closed loop, all off by default.

    Attributes:
        calibration_error: the controller's K has fx, fy, cx, cy off by these fractions (4,)
            (0.05: 5 % too large; one number in the file sets all four, a list of 4 each); it
            plans, estimates poses and computes features with it.
        depth_error: the depths in the interaction matrix are off by this fraction.
        actuation_noise_linear, actuation_noise_angular: standard deviation of Gaussian noise
            added to each component of the applied twist [m/s], [rad/s].
        actuation_delay_steps: the twist applied at a step is the one computed this many steps
            before (zero before the first).
        push_at_s, push_position_m: a disturbance: at this time [s] the camera is displaced at
            once by ``push_position_m`` (3,) [m], in the camera frame (both or neither); the
            episode runs until then (a push at the goal tests how the camera comes back).
        seed: seed of the actuation noise.
    """

    calibration_error: tuple[float, float, float, float] = setting(
        (0.0, 0.0, 0.0, 0.0), "fx, fy, cx, cy off by this fraction (or a list of 4)",
        read=intrinsic_fractions(INTRINSICS),
    )  # fmt: skip
    depth_error: float = setting(
        0.0, "the depths of the interaction matrix off by this fraction", read=fraction()
    )
    actuation_noise_linear: float = setting(
        0.0, "std of Gaussian noise on the applied twist", unit="m/s", read=nonnegative("m/s")
    )
    actuation_noise_angular: float = setting(
        0.0, "std of Gaussian noise on the applied twist", unit="rad/s", read=nonnegative("rad/s")
    )
    actuation_delay_steps: int = setting(0, "the twist applied is the one computed this many steps before",
                                         read=count())  # fmt: skip
    push_at_s: float | None = setting(
        None,
        "a push: the camera displaced at this time",
        unit="s",
        read=nonnegative("s"),
        example=2.0,
    )
    push_position_m: tuple[float, float, float] | None = setting(
        None,
        "by this much, in the camera frame (with push_at_s)",
        unit="m",
        read=triple(),
        example=[0.05, 0.0, 0.0],
    )
    seed: int = setting(0, "seed of the actuation noise", read=count())

    def __post_init__(self) -> None:
        e = self.calibration_error  # one number from Python means all four, as in a file
        if np.ndim(e) == 0:
            object.__setattr__(self, "calibration_error", (float(e),) * 4)


#: The registered sensors (``[sensor] type``, ``--sensor``), built-ins first: render, projection.
SENSOR_TYPES = names_of(SENSOR_GROUP)


@dataclass(frozen=True)
class SensorSettings:
    """The ``[sensor]`` table: how features are measured.

    Attributes:
        type: ``render`` (offscreen image, OpenCV detection) or ``projection`` (the analytic
            projection of the target points plus noise, for large studies).
        marker_radius_m: radius of the sphere drawn at each target point [m]; ``None``: 2 % of
            the target's size (its largest distance between two points).
        noise_px: standard deviation of Gaussian pixel noise added to every measured feature [px].
        drop_rate: probability that a frame is lost (no measurement at that step).
        max_lost_frames: a feature missing (or a frame lost, or a frame in which pose estimation
            failed) for more consecutive frames than this stops the camera and ends the episode
            (``feature_lost``, ``sensing_failed``); a shorter loss is bridged by the last pose
            estimate moved by the commanded twist, and counted in the log.
        teaching_frames: frames averaged at each taught view (desired and initial), so that the
            desired features ``uv_star`` carry ``noise_px / sqrt(teaching_frames)`` of noise.
        seed: seed of the sensor's random numbers (noise, drops), so that episodes are reproducible.
    """

    type: str = setting(
        "render",
        "render (the image and OpenCV) | projection | a plug-in's",
        read=choice(lambda: SENSOR_TYPES),
    )
    marker_radius_m: float | None = setting(
        None,
        "the markers' radius; unset: 2 % of the target's size",
        unit="m",
        read=positive("m"),
        example=0.01,
    )
    noise_px: float = setting(
        0.0, "std of Gaussian pixel noise on every feature", unit="px", read=nonnegative("px")
    )
    drop_rate: float = setting(
        0.0,
        "probability that a frame is lost",
        read=number_in(lambda x: 0.0 <= x < 1.0, "a probability in [0, 1)"),
    )
    max_lost_frames: int = setting(5, "frames a loss is bridged before the episode stops", read=count())
    teaching_frames: int = setting(25, "frames averaged at each taught view", read=how_many("frames"))
    seed: int = setting(0, "seed of the noise and the drops", read=count())


@dataclass(frozen=True, eq=False)
class Scenario:
    """A parsed, validated scenario (see the module docstring)."""

    name: str
    description: str
    camera: Camera
    target_points: Array  # (N, 3) [m], object frame
    T_wo: Pose  # object frame in the world
    T_wc_initial: Pose
    T_wc_desired: Pose
    constraints: ConstraintSettings
    step: float  # gamma of eq. (11)
    source: str  # the file, or "builtin:NAME"
    servo: ServoSettings = ServoSettings()
    sensor: SensorSettings = SensorSettings()
    faults: FaultSettings = FaultSettings()  # [faults]: what goes wrong in the loop
    replan_period_s: float | None = None  # [planner]: replan every so often in the loop; None: never
    planner_method: str = DEFAULT_METHOD  # [planner] method: "waypoint" (the paper) or "path" (one QP)
    smoothing: float = DEFAULT_SMOOTHING  # [planner] smoothing: the whole-path QP's length [progress]
    planner_rotation: str = "geodesic"  # [planner] rotation: "geodesic" (the paper) or "adapt"
    robot: RobotSettings = FREE_CAMERA  # [robot]: the free camera, or an arm carrying it
    cbf: CBFSettings = dataclasses.field(default_factory=CBFSettings)  # [cbf]: the barrier filter
    vpc: VPCSettings = dataclasses.field(default_factory=VPCSettings)  # [vpc]: the predictive controller
    apriltag: AprilTag | None = None  # [target] apriltag: the target is a tag, its corners the points
    #: The tables of plug-in controllers, by controller name: each its settings dataclass
    #: (:attr:`vsplan.controllers.ControllerSpec.settings`); a table not given is not here.
    controller_settings: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    #: The tables of plug-in constraint kinds, by kind name, likewise
    #: (:attr:`vsplan.constraints.kinds.ConstraintSpec.settings`): each given kind is planned with.
    constraint_settings: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    @property
    def target_points_world(self) -> Array:
        """Target points in the world (N, 3) [m]."""
        return self.T_wo.transform(self.target_points)

    @property
    def marker_radius_m(self) -> float:
        """Radius of the marker spheres [m] (the sensor setting, or 2 % of the target size); 0
        for a tag, whose corners are points."""
        return marker_radius(self.sensor, self.target_points, self.apriltag)


def marker_radius(sensor: SensorSettings, points: Array, tag: AprilTag | None) -> float:
    """``sensor.marker_radius_m``, or 2 % of the largest distance between two of ``points``; 0
    for a tag."""
    if tag is not None:
        return 0.0
    if sensor.marker_radius_m is not None:
        return sensor.marker_radius_m
    d = points[:, None, :] - points[None, :, :]
    return 0.02 * float(np.linalg.norm(d, axis=-1).max())


@dataclass(frozen=True, eq=False)
class TaughtImage:
    """A view given as an image (``[initial]`` or ``[desired]`` ``image = "..."``): what a
    teacher needs to estimate the camera pose from it (the simulator's, :mod:`vsplan_sim.teach`)."""

    field: str  # "initial.image": the field errors name
    path: Path  # resolved against the scenario file's directory
    camera: Camera
    points_o: Array  # (N, 3) [m] the target's points, object frame
    T_wo: Pose
    marker_radius_m: float
    apriltag: AprilTag | None = None  # the target is this tag (its corners are ``points_o``)


#: Estimates the camera pose ``T_wc`` of a :class:`TaughtImage` (raises :class:`InputError`).
Teacher = Callable[[TaughtImage], Pose]
ORIENTATIONS = ("rotvec", "rpy", "quat_wxyz", "look_at")
#: The keys each table may hold (an unknown key is an error naming the closest known one).
TABLE_KEYS: dict[str, tuple[str, ...]] = {
    "camera": ("width", "height", "fx", "fy", "cx", "cy", "skew"),
    "target": ("points", "apriltag", "position", *ORIENTATIONS[:3]),
    "initial": ("position", *ORIENTATIONS, "up", "image"),
    "desired": ("position", *ORIENTATIONS, "up", "image"),
    "constraints": (
        "margin_px", "margin_u_px", "margin_v_px", "planning_margin_px", "planning_margin_u_px",
        "planning_margin_v_px", "calibration_uncertainty", "depth_uncertainty", "depth_min_m",
        "workspace_min", "workspace_max", "separation_px",
    ),
    "planner": tuple(f.name for f in fields(PlannerSettings)),
    "servo": tuple(f.name for f in fields(ServoSettings)),
    "faults": tuple(f.name for f in fields(FaultSettings)),
    "sensor": tuple(f.name for f in fields(SensorSettings)),
    "robot": ROBOT_KEYS,
    "cbf": tuple(f.name for f in fields(CBFSettings)),
    "vpc": tuple(f.name for f in fields(VPCSettings)),
}  # fmt: skip
TOP_LEVEL_KEYS = ("name", "description", *TABLE_KEYS)
#: Keys that moved to another table (version 0.3.0): each an error naming where it is now.
MOVED_KEYS: dict[str, dict[str, str]] = {"servo": dict.fromkeys(TABLE_KEYS["faults"], "faults")}
CONSTRAINT_KEYS, PLANNER_KEYS = TABLE_KEYS["constraints"], TABLE_KEYS["planner"]
