"""Scenario files (TOML or JSON, chosen by the extension) and the built-in scenarios.

A scenario holds everything needed to plan and run an episode. Lengths are in metres, angles
in radians, pixels in px; poses are given in the world frame. Schema (optional keys marked)::

    name = "paper"                 # optional, default: the file stem
    description = "..."            # optional, one line
    [camera]                       # width, height [px]; fx, fy, cx, cy, skew (optional) [px]
    [target]                       # points (N >= 4, not on one line, object frame) or apriltag = {family, id,
                                   # size_m} (see vsplan.target); position; orientation (optional)
    [initial]                      # camera pose: position; exactly one orientation form;
                                   # or image = "IMAGE.png" (taught, see TaughtImage)
    [desired]                      # the same keys as [initial]
    [constraints]                  # all optional, see ConstraintSettings
    [planner]                      # step (optional): gamma of eq. (11); method, smoothing,
                                   # rotation, replan_period_s (optional)
    [servo]                        # optional, see ServoSettings
    [sensor]                       # optional, see SensorSettings
    [robot]                        # optional: an arm carrying the camera, see vsplan.robot.settings
    [cbf], [vpc]                   # optional: the online controllers, see vsplan.settings.controllers

An orientation is exactly one of ``rotvec`` (u*theta), ``rpy`` (R = Rz(yaw) Ry(pitch)
Rx(roll)), ``quat_wxyz`` or, for cameras, ``look_at`` (a world point on the optical axis) with an
optional ``up`` (the world direction that appears up in the image, default +z). The target's
orientation defaults to the identity. Unknown keys are errors that name them.

Every problem with the input raises :class:`~vsplan.errors.InputError` naming the file, the
field, the value and what was expected.
"""

from __future__ import annotations

import dataclasses
import json
import math
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vsplan.camera import Camera
from vsplan.errors import InputError, check_choice, did_you_mean
from vsplan.poses import Pose, pose_vector
from vsplan.robot.ik import POSE_CHECK_TOL, beyond_reach, inverse_kinematics, pose_error, reach_pose
from vsplan.robot.panda import ROBOT_MODELS
from vsplan.robot.settings import DEFAULT_JOINT_MARGIN_RAD, FREE_CAMERA, ROBOT_KEYS, RobotSettings
from vsplan.rotations import exp_so3, from_quat_wxyz, from_rpy, look_at
from vsplan.settings.controllers import CBFSettings, VPCSettings
from vsplan.settings.limits import check_step_count
from vsplan.target import TAG_FAMILIES, AprilTag

__all__ = [
    "SENSOR_TYPES",
    "TABLE_KEYS",
    "ConstraintSettings",
    "Scenario",
    "SensorSettings",
    "ServoSettings",
    "TaughtImage",
    "builtin_scenarios",
    "builtin_text",
    "depth_error_bound",
    "load_scenario",
    "scenario_from_dict",
    "scenario_to_toml",
    "toml_value",
]

Array = NDArray[np.float64]

#: Default planning margin above the hard margin [px], see ConstraintSettings.
PLANNING_MARGIN_OFFSET_PX = 2.0
DEFAULT_MARGIN_PX = 20.0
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
QUAT_NORM_TOL = 1e-3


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

    Faults (all off by default):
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

    gain: float = 4.0
    dt: float = 0.01
    max_steps: int | None = None
    convergence_px: float = 0.2
    convergence_window: int = 25
    interaction: str | None = None
    max_linear_speed: float = 0.5
    max_angular_speed: float = 1.0
    waypoint_period_s: float = 0.04
    timing: str = DEFAULT_TIMING
    max_linear_acceleration: float = 1.0
    max_angular_acceleration: float = 2.0
    feature_filter_gain: float = 0.1
    feedback_damping: float | None = None
    calibration_error: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    depth_error: float = 0.0
    actuation_noise_linear: float = 0.0
    actuation_noise_angular: float = 0.0
    actuation_delay_steps: int = 0
    push_at_s: float | None = None
    push_position_m: tuple[float, float, float] | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        e = self.calibration_error  # one number from Python means all four, as in a file
        if np.ndim(e) == 0:
            object.__setattr__(self, "calibration_error", (float(e),) * 4)


SENSOR_TYPES = ("render", "projection")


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

    type: str = "render"
    marker_radius_m: float | None = None
    noise_px: float = 0.0
    drop_rate: float = 0.0
    max_lost_frames: int = 5
    teaching_frames: int = 25
    seed: int = 0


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
    replan_period_s: float | None = None  # [planner]: replan every so often in the loop; None: never
    planner_method: str = DEFAULT_METHOD  # [planner] method: "waypoint" (the paper) or "path" (one QP)
    smoothing: float = DEFAULT_SMOOTHING  # [planner] smoothing: the whole-path QP's length [progress]
    planner_rotation: str = "geodesic"  # [planner] rotation: "geodesic" (the paper) or "adapt"
    robot: RobotSettings = FREE_CAMERA  # [robot]: the free camera, or an arm carrying it
    cbf: CBFSettings = dataclasses.field(default_factory=CBFSettings)  # [cbf]: the barrier filter
    vpc: VPCSettings = dataclasses.field(default_factory=VPCSettings)  # [vpc]: the predictive controller
    apriltag: AprilTag | None = None  # [target] apriltag: the target is a tag, its corners the points

    @property
    def target_points_world(self) -> Array:
        """Target points in the world (N, 3) [m]."""
        return self.T_wo.transform(self.target_points)

    @property
    def marker_radius_m(self) -> float:
        """Radius of the marker spheres [m] (the sensor setting, or 2 % of the target size); 0
        for a tag, whose corners are points."""
        return _marker_radius(self.sensor, self.target_points, self.apriltag)


def _marker_radius(sensor: SensorSettings, points: Array, tag: AprilTag | None) -> float:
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


# --------------------------------------------------------------------------- the keys of every table

_ORIENTATIONS = ("rotvec", "rpy", "quat_wxyz", "look_at")
#: The keys each table may hold (an unknown key is an error naming the closest known one).
TABLE_KEYS: dict[str, tuple[str, ...]] = {
    "camera": ("width", "height", "fx", "fy", "cx", "cy", "skew"),
    "target": ("points", "apriltag", "position", *_ORIENTATIONS[:3]),
    "initial": ("position", *_ORIENTATIONS, "up", "image"),
    "desired": ("position", *_ORIENTATIONS, "up", "image"),
    "constraints": (
        "margin_px", "margin_u_px", "margin_v_px", "planning_margin_px", "planning_margin_u_px",
        "planning_margin_v_px", "calibration_uncertainty", "depth_uncertainty", "depth_min_m",
        "workspace_min", "workspace_max", "separation_px",
    ),
    "planner": ("step", "replan_period_s", "method", "smoothing", "rotation"),
    "servo": tuple(f.name for f in fields(ServoSettings)),
    "sensor": tuple(f.name for f in fields(SensorSettings)),
    "robot": ROBOT_KEYS,
    "cbf": tuple(f.name for f in fields(CBFSettings)),
    "vpc": tuple(f.name for f in fields(VPCSettings)),
}  # fmt: skip
TOP_LEVEL_KEYS = ("name", "description", *TABLE_KEYS)
CONSTRAINT_KEYS, PLANNER_KEYS = TABLE_KEYS["constraints"], TABLE_KEYS["planner"]
#: Largest magnitude of any number of a scenario (lengths [m], angles [rad], pixels, gains): far
#: beyond any real setup, and small enough that no product or square of two overflows.
MAX_MAGNITUDE = 1e6

# --------------------------------------------------------------------------- field readers


def _is_number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


def _is_bounded(x: Any) -> bool:
    """A number, finite and of magnitude at most ``MAX_MAGNITUDE``."""
    return _is_number(x) and math.isfinite(x) and abs(x) <= MAX_MAGNITUDE


_BOUNDED = "finite, of magnitude <= 1e6"


class _Table:
    """Reads the keys of one table, naming each field ``prefix.key`` in errors.

    Every key must be one of ``known``: an unknown one (a misspelling) is reported at once,
    before any missing key, with the closest known key suggested."""

    def __init__(self, data: Any, prefix: str, known: tuple[str, ...]) -> None:
        if not isinstance(data, Mapping):
            raise InputError(prefix or "scenario", data, "a table")
        self.data, self.prefix = data, prefix
        for key in data:
            if key not in known:
                what = "table or key" if not prefix else "key"
                raise InputError(
                    self.field(key),
                    data[key],
                    f"a known {what}{did_you_mean(key, known)}: one of {', '.join(known)}",
                )

    def field(self, key: str) -> str:
        name = key if str(key).isidentifier() else repr(key)  # a key with spaces or newlines quoted
        return f"{self.prefix}.{name}" if self.prefix else name

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, expected: str, default: Any = ...) -> Any:
        if key not in self.data:
            if default is ...:
                raise InputError(self.field(key), None, expected, missing=True)
            return default
        return self.data[key]

    def number(
        self,
        key: str,
        default: Any = ...,
        *,
        check: Callable[[float], bool] | None = None,
        expected: str = "a finite number",
    ) -> float:
        value = self.raw(key, expected, default)
        if value is default and default is not ...:
            return value
        if not _is_number(value) or not math.isfinite(value) or (check and not check(value)):
            raise InputError(self.field(key), value, expected)
        if not _is_bounded(value):
            raise InputError(self.field(key), value, f"{expected} ({_BOUNDED})")
        return float(value)

    def integer(self, key: str, *, expected: str, minimum: int = 1) -> int:
        value = self.raw(key, expected)
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if not isinstance(value, int) or isinstance(value, bool) or value < minimum:
            raise InputError(self.field(key), value, expected)
        return value

    def string(self, key: str, default: str) -> str:
        value = self.raw(key, "a string", default)
        if not isinstance(value, str):
            raise InputError(self.field(key), value, "a string")
        return value

    def vector(self, key: str, n: int, default: Any = ..., *, what: str = "numbers") -> Array:
        expected = f"a list of {n} finite {what}"
        value = self.raw(key, expected, default)
        if value is default and default is not ...:
            return value
        if (
            not isinstance(value, list | tuple)
            or len(value) != n
            or not all(_is_number(x) and math.isfinite(x) for x in value)
        ):
            raise InputError(self.field(key), value, expected)
        if not all(_is_bounded(x) for x in value):
            raise InputError(self.field(key), value, f"a list of {n} {what}, each {_BOUNDED}")
        return np.array(value, dtype=float)

    def points(self, key: str) -> Array:
        expected = "a list of at least 4 points [x, y, z] of finite numbers [m]"
        value = self.raw(key, expected)
        if not isinstance(value, list | tuple) or len(value) < 4:
            raise InputError(self.field(key), value, expected)
        for k, p in enumerate(value):
            if not isinstance(p, list | tuple) or len(p) != 3 or not all(_is_bounded(x) for x in p):
                raise InputError(
                    f"{self.field(key)}[{k}]", p, f"a point [x, y, z] of 3 numbers [m], each {_BOUNDED}"
                )
        return np.array(value, dtype=float)

    def subtable(self, key: str, *, required: bool) -> _Table | None:
        if key not in self.data:
            if required:
                raise InputError(self.field(key), None, "a table", missing=True)
            return None
        return _Table(self.data[key], self.field(key), TABLE_KEYS[key])


def _orientation(table: _Table, position: Array, *, camera: bool, prefix: str = "") -> Array:
    """The orientation of a table's pose: exactly one of the forms (keys ``prefix + form``)."""
    forms = _ORIENTATIONS if camera else _ORIENTATIONS[:3]
    given = [f for f in forms if table.has(prefix + f)]
    if len(given) > 1:
        raise InputError(
            table.field(prefix + given[1]),
            table.data[prefix + given[1]],
            f"exactly one orientation form, but {' and '.join(prefix + g for g in given)} are both given",
        )
    if table.has("up") and given != ["look_at"]:
        raise InputError(table.field("up"), table.data["up"], "up only together with look_at")
    if not given:
        if camera:
            raise InputError(
                table.prefix,
                None,
                f"an orientation: exactly one of {', '.join(forms)}",
                missing=True,
            )
        return np.eye(3)
    form = given[0]
    if form == "rotvec":
        return exp_so3(table.vector(prefix + "rotvec", 3))
    if form == "rpy":
        return from_rpy(table.vector(prefix + "rpy", 3))
    if form == "quat_wxyz":
        key = prefix + "quat_wxyz"
        q = table.vector(key, 4)
        if abs(np.linalg.norm(q) - 1.0) > QUAT_NORM_TOL:
            raise InputError(
                table.field(key),
                q.tolist(),
                f"a unit quaternion [w, x, y, z] (norm 1 +- {QUAT_NORM_TOL}, got {np.linalg.norm(q):.6g})",
            )
        return from_quat_wxyz(q)
    target = table.vector("look_at", 3)
    up = table.vector("up", 3, np.array([0.0, 0.0, 1.0]))
    if np.linalg.norm(target - position) < 1e-9:
        raise InputError(table.field("look_at"), target.tolist(), "a point different from the position")
    try:
        return look_at(position, target, up)
    except ValueError:
        raise InputError(
            table.field("up"),
            up.tolist(),
            "a direction not parallel to the viewing direction look_at - position",
        ) from None


def _pose(table: _Table, *, camera: bool) -> Pose:
    position = table.vector("position", 3)
    return Pose(_orientation(table, position, camera=camera), position)


def _view(table: _Table, source: str, teach: Teacher | None, taught: Callable[[Path], TaughtImage]) -> Pose:
    """The camera pose of ``[initial]`` or ``[desired]``: given, or taught from its ``image``
    (a path relative to the scenario file) by ``teach``."""
    if not table.has("image"):
        return _pose(table, camera=True)
    given = [key for key in ("position", *_ORIENTATIONS, "up") if table.has(key)]
    if given:
        raise InputError(
            table.field(given[0]), table.raw(given[0], ""), "no pose beside an image (one or the other)"
        )
    image = table.string("image", "")
    base = Path(source).parent if not source.startswith("builtin:") else Path(".")
    path = base / image
    if teach is None:
        raise InputError(
            table.field("image"), str(path),
            "a pose: a view is taught from an image by the simulator (the vsplan command line, or "
            "vsplan_sim.teach.load_scenario)",
        )  # fmt: skip
    return teach(taught(path))


def _camera(table: _Table) -> Camera:
    width = table.integer("width", expected="a positive integer number of pixels")
    height = table.integer("height", expected="a positive integer number of pixels")
    # (Camera checks the upper bound)
    cam = Camera(
        width=width,
        height=height,
        fx=table.number("fx"),
        fy=table.number("fy"),
        cx=table.number("cx"),
        cy=table.number("cy"),
        skew=table.number("skew", 0.0),
    )
    return cam


def _constraints(table: _Table | None, camera: Camera) -> ConstraintSettings:
    if table is None:
        table = _Table({}, "constraints", CONSTRAINT_KEYS)
    nonneg = {"check": lambda x: x >= 0.0, "expected": "a finite number >= 0 [px]"}
    margin = table.number("margin_px", DEFAULT_MARGIN_PX, **nonneg)
    m_u = table.number("margin_u_px", margin, **nonneg)
    m_v = table.number("margin_v_px", margin, **nonneg)
    planning = table.number("planning_margin_px", None, **nonneg) if table.has("planning_margin_px") else None
    p_u = table.number(
        "planning_margin_u_px",
        m_u + PLANNING_MARGIN_OFFSET_PX if planning is None else planning,
        **nonneg,
    )
    p_v = table.number(
        "planning_margin_v_px",
        m_v + PLANNING_MARGIN_OFFSET_PX if planning is None else planning,
        **nonneg,
    )
    for key, value, size, axis in (
        ("margin_u_px", m_u, camera.width, "width"),
        ("margin_v_px", m_v, camera.height, "height"),
        ("planning_margin_u_px", p_u, camera.width, "width"),
        ("planning_margin_v_px", p_v, camera.height, "height"),
    ):
        if 2.0 * value >= size:
            raise InputError(
                table.field(key),
                value,
                f"a margin that leaves room: 2 x margin < image {axis} {size} px",
            )
    for key, value, hard in (
        ("planning_margin_u_px", p_u, m_u),
        ("planning_margin_v_px", p_v, m_v),
    ):
        if value < hard:
            raise InputError(table.field(key), value, f"a planning margin >= the margin {hard} px")
    depth_min = table.number(
        "depth_min_m", DEFAULT_DEPTH_MIN_M, check=lambda x: x > 0.0, expected="a positive depth [m]"
    )
    lower = table.vector("workspace_min", 3, None)
    upper = table.vector("workspace_max", 3, None)
    if (lower is None) != (upper is None):
        missing = "workspace_max" if upper is None else "workspace_min"
        raise InputError(table.field(missing), None, "workspace_min and workspace_max together", missing=True)
    if lower is not None and not np.all(lower < upper):
        raise InputError(
            table.field("workspace_max"),
            upper.tolist(),
            f"a non-empty box: every component > workspace_min {lower.tolist()}",
        )
    given = any(table.has(k) for k in ("planning_margin_px", "planning_margin_u_px", "planning_margin_v_px"))
    uncertainty = {"check": lambda x: 0.0 <= x < 0.5, "expected": "a fraction in [0, 0.5), e.g. 0.05"}
    calibration = table.number("calibration_uncertainty", DEFAULT_CALIBRATION_UNCERTAINTY, **uncertainty)
    depth = table.number("depth_uncertainty", DEFAULT_DEPTH_UNCERTAINTY, **uncertainty)
    depth_error_bound(calibration, depth, table.field("depth_uncertainty"))
    separation = table.number("separation_px", DEFAULT_SEPARATION_PX, **nonneg)
    return ConstraintSettings(
        m_u, m_v, p_u, p_v, depth_min, lower, upper, given, calibration, depth, separation
    )  # fmt: skip


def _positive(table: _Table, key: str, default: float, unit: str) -> float:
    return table.number(key, default, check=lambda x: x > 0.0, expected=f"a positive number [{unit}]")


def _triple(v: Array | None) -> tuple[float, float, float] | None:
    return None if v is None else (float(v[0]), float(v[1]), float(v[2]))


def _nonnegative(table: _Table, key: str, unit: str, default: float = 0.0) -> float:
    return table.number(key, default, check=lambda x: x >= 0.0, expected=f"a finite number >= 0 [{unit}]")


def _fraction(table: _Table, key: str) -> float:
    return table.number(
        key, 0.0, check=lambda x: -0.5 < x < 0.5, expected="a fraction in (-0.5, 0.5), e.g. 0.05"
    )


#: The intrinsics ``servo.calibration_error`` puts off, in the order of its list.
INTRINSICS = ("fx", "fy", "cx", "cy")


def _calibration_error(table: _Table) -> tuple[float, float, float, float]:
    """``[servo] calibration_error``: one fraction for fx, fy, cx, cy, or a list of 4, each in
    (-0.5, 0.5)."""
    key, expected = (
        "calibration_error",
        "a fraction in (-0.5, 0.5), e.g. 0.05, or a list of 4 (fx, fy, cx, cy)",
    )
    value = table.raw(key, expected, 0.0)
    listed = isinstance(value, list | tuple)
    if listed and len(value) != len(INTRINSICS):
        raise InputError(table.field(key), value, expected)
    for k, e in enumerate(value if listed else [value]):
        if not _is_number(e) or not math.isfinite(e) or not -0.5 < e < 0.5:
            raise InputError(f"{table.field(key)}[{k}]" if listed else table.field(key), e, expected)
    return tuple(float(e) for e in value) if listed else (float(value),) * 4  # type: ignore[return-value]


def _count(table: _Table, key: str, default: int) -> int:
    if not table.has(key):
        return default
    return table.integer(key, expected="an integer >= 0", minimum=0)


def _servo(table: _Table | None) -> ServoSettings:
    if table is None:
        return ServoSettings()
    d = ServoSettings()
    max_steps = None
    if table.has("max_steps"):
        max_steps = table.integer("max_steps", expected="an integer number of steps >= 1")
    interaction = None
    if table.has("interaction"):
        interaction = check_choice(
            table.field("interaction"), table.string("interaction", ""), INTERACTION_TYPES
        )
    out = ServoSettings(
        gain=_positive(table, "gain", d.gain, "1/s"),
        dt=_positive(table, "dt", d.dt, "s"),
        max_steps=max_steps,
        convergence_px=_positive(table, "convergence_px", d.convergence_px, "px"),
        convergence_window=(
            table.integer("convergence_window", expected="an integer number of frames >= 1")
            if table.has("convergence_window")
            else d.convergence_window
        ),
        interaction=interaction,
        max_linear_speed=_positive(table, "max_linear_speed", d.max_linear_speed, "m/s"),
        max_angular_speed=_positive(table, "max_angular_speed", d.max_angular_speed, "rad/s"),
        waypoint_period_s=_positive(table, "waypoint_period_s", d.waypoint_period_s, "s"),
        timing=check_choice(table.field("timing"), table.string("timing", d.timing), TIMINGS),
        max_linear_acceleration=_positive(
            table, "max_linear_acceleration", d.max_linear_acceleration, "m/s^2"
        ),
        max_angular_acceleration=_positive(
            table, "max_angular_acceleration", d.max_angular_acceleration, "rad/s^2"
        ),
        feature_filter_gain=table.number(
            "feature_filter_gain",
            d.feature_filter_gain,
            check=lambda x: 0.0 < x <= 1.0,
            expected="a fraction in (0, 1] (1: no filter)",
        ),
        feedback_damping=(
            _nonnegative(table, "feedback_damping", "normalized units")
            if table.has("feedback_damping")
            else None
        ),
        calibration_error=_calibration_error(table),
        depth_error=_fraction(table, "depth_error"),
        actuation_noise_linear=_nonnegative(table, "actuation_noise_linear", "m/s"),
        actuation_noise_angular=_nonnegative(table, "actuation_noise_angular", "rad/s"),
        actuation_delay_steps=_count(table, "actuation_delay_steps", 0),
        push_at_s=_nonnegative(table, "push_at_s", "s") if table.has("push_at_s") else None,
        push_position_m=_triple(table.vector("push_position_m", 3, None)),
        seed=_count(table, "seed", 0),
    )
    if (out.push_at_s is None) != (out.push_position_m is None):
        missing = "push_position_m" if out.push_position_m is None else "push_at_s"
        raise InputError(table.field(missing), None, "push_at_s and push_position_m together", missing=True)
    return out


def _optional_margin(table: _Table) -> float | None:
    return _nonnegative(table, "margin_px", "px") if table.has("margin_px") else None


def _cbf(table: _Table | None) -> CBFSettings:
    if table is None:
        return CBFSettings()
    d = CBFSettings()
    return CBFSettings(
        alpha=_positive(table, "alpha", d.alpha, "1/s"),
        margin_px=_optional_margin(table),
        slack_weight=_positive(table, "slack_weight", d.slack_weight, "(m/s)^2 per (px/s)^2"),
    )


def _vpc(table: _Table | None) -> VPCSettings:
    if table is None:
        return VPCSettings()
    d = VPCSettings()

    def steps(key: str, default: int) -> int:
        if not table.has(key):
            return default
        return table.integer(key, expected="an integer >= 1")

    return VPCSettings(
        horizon=steps("horizon", d.horizon),
        step_periods=steps("step_periods", d.step_periods),
        effort_weight=_positive(table, "effort_weight", d.effort_weight, "per (m/s)^2"),
        smoothness_weight=_nonnegative(table, "smoothness_weight", "per (m/s)^2", d.smoothness_weight),
        iterations=steps("iterations", d.iterations),
        margin_px=_optional_margin(table),
        slack_weight=_positive(table, "slack_weight", d.slack_weight, "per px^2"),
    )


def _sensor(table: _Table | None) -> SensorSettings:
    if table is None:
        return SensorSettings()
    radius = _positive(table, "marker_radius_m", None, "m") if table.has("marker_radius_m") else None
    kind = check_choice(table.field("type"), table.string("type", "render"), SENSOR_TYPES)
    drop_rate = table.number(
        "drop_rate", 0.0, check=lambda x: 0.0 <= x < 1.0, expected="a probability in [0, 1)"
    )
    out = SensorSettings(
        type=kind,
        marker_radius_m=radius,
        noise_px=_nonnegative(table, "noise_px", "px"),
        drop_rate=drop_rate,
        max_lost_frames=_count(table, "max_lost_frames", SensorSettings.max_lost_frames),
        teaching_frames=table.integer("teaching_frames", expected="an integer number of frames >= 1")
        if table.has("teaching_frames")
        else SensorSettings.teaching_frames,
        seed=_count(table, "seed", 0),
    )
    return out


def _check_views(s: Scenario) -> None:
    """Initial and desired views: every point in front, inside the margin; cameras in the box;
    a path of at most ``MAX_STEPS`` steps of eq. (11)."""
    check_step_count(float(np.linalg.norm(pose_vector(s.T_wc_initial, s.T_wc_desired))), s.step)
    c = s.constraints
    points = s.target_points_world
    for name, T_wc in (("initial", s.T_wc_initial), ("desired", s.T_wc_desired)):
        if c.workspace_min is not None and not (
            np.all(T_wc.t >= c.workspace_min) and np.all(T_wc.t <= c.workspace_max)
        ):
            raise InputError(
                f"{name}.position",
                T_wc.t.tolist(),
                f"a camera inside the workspace box {c.workspace_min.tolist()} .. {c.workspace_max.tolist()}",
            )
        if s.apriltag is not None and s.T_wo.inverse().transform(T_wc.t[None])[0, 2] <= 0.0:
            raise InputError(
                f"{name}.position",
                T_wc.t.tolist(),
                "a camera in front of the AprilTag (z > 0 in the target frame: the tag faces +z)",
            )
        uv, Z = s.camera.project(points, T_wc)
        for k in range(len(points)):
            if Z[k] < c.depth_min_m:
                raise InputError(
                    f"{name}",
                    f"target point {k} at depth {Z[k]:.4g} m",
                    f"every target point at depth >= depth_min_m {c.depth_min_m} m in front of the camera",
                )
            du = min(uv[k, 0], s.camera.width - uv[k, 0])
            dv = min(uv[k, 1], s.camera.height - uv[k, 1])
            if du < c.margin_u_px or dv < c.margin_v_px:
                raise InputError(
                    f"{name}",
                    f"target point {k} at pixel ({uv[k, 0]:.1f}, {uv[k, 1]:.1f})",
                    f"every target point at least {c.margin_u_px:g} px (u) and {c.margin_v_px:g} px (v) "
                    f"inside the {s.camera.width}x{s.camera.height} image",
                )


def _robot(table: _Table | None) -> RobotSettings:
    if table is None:
        return FREE_CAMERA
    model = check_choice(table.field("model"), table.string("model", "free"), ("free", *ROBOT_MODELS))
    if model == "free":
        for key in table.data:
            if key != "model":
                raise InputError(
                    table.field(key), table.data[key], f"no {key} for the free camera (robot.model = 'free')"
                )
        return FREE_CAMERA
    arm = ROBOT_MODELS[model]
    T_wb = Pose(
        _orientation(table, np.zeros(3), camera=False, prefix="base_"),
        table.vector("base_position", 3, np.zeros(3)),
    )
    default_t = FREE_CAMERA.T_fc.t
    T_fc = Pose(
        _orientation(table, default_t, camera=False, prefix="hand_eye_"),
        table.vector("hand_eye_position", 3, default_t),
    )
    margin = table.number(
        "joint_margin_rad", DEFAULT_JOINT_MARGIN_RAD, check=lambda x: 0.0 <= x < 0.5,
        expected="a joint margin in [0, 0.5) [rad]",
    )  # fmt: skip
    q = None
    if table.has("q_initial"):
        q = table.vector("q_initial", arm.dof, what="joint angles [rad]")
        for j in range(arm.dof):
            if not arm.q_min[j] <= q[j] <= arm.q_max[j]:
                raise InputError(
                    f"{table.field('q_initial')}[{j}]", float(q[j]),
                    f"{arm.joint_names[j]} within its limits [{arm.q_min[j]}, {arm.q_max[j]}] rad",
                )  # fmt: skip
    plan_joints = table.raw("plan_joints", "true or false", True)
    if not isinstance(plan_joints, bool):
        raise InputError(table.field("plan_joints"), plan_joints, "true or false")
    return RobotSettings(model, T_wb, T_fc, q, margin, plan_joints)


def _with_arm_configuration(s: Scenario) -> Scenario:
    """An arm scenario with its initial configuration resolved, once both views are checked
    reachable (see :mod:`vsplan.robot.settings`)."""
    robot = s.robot
    mount = robot.mount
    if mount is None:
        return s
    if robot.q_initial is not None:
        dp, dR = pose_error(mount, robot.q_initial, s.T_wc_initial)
        if dp > POSE_CHECK_TOL[0] or dR > POSE_CHECK_TOL[1]:
            raise InputError(
                "robot.q_initial", robot.q_initial.tolist(),
                f"the joints of the initial view: they put the camera {dp * 1e3:.3g} mm and "
                f"{dR * 1e3:.3g} mrad from it (at most 1 mm and 1 mrad)",
            )  # fmt: skip
        q0 = reach_pose(mount.with_margin(0.0), robot.q_initial, s.T_wc_initial.R, s.T_wc_initial.t)
        q0 = robot.q_initial if q0 is None else q0
    else:
        q0 = inverse_kinematics(mount, s.T_wc_initial)
        if q0 is None:
            raise _beyond_reach(s, "initial", mount.arm.q_neutral)
    desired = s.T_wc_desired
    if reach_pose(mount, q0, desired.R, desired.t) is None and inverse_kinematics(mount, desired) is None:
        raise _beyond_reach(s, "desired", q0)
    return replace(s, robot=replace(robot, q_initial=q0))


#: The base moves tried for a view beyond reach, in shares of its gap to the nearest pose reached.
BASE_MOVES = (1.5, 2.0, 3.0)


def _beyond_reach(s: Scenario, view: str, prefer: Array) -> InputError:
    """The error of an arm scenario whose ``view`` the arm does not reach: how far beyond reach
    it is, which joints bind, and what to change (a base position from which the arm reaches
    both views, where moving the base along the views' gaps finds one)."""
    robot, mount = s.robot, s.robot.mount
    views = {"initial": s.T_wc_initial, "desired": s.T_wc_desired}
    T_wc = views[view]
    dp, dR, binding, near = beyond_reach(mount, T_wc, prefer)
    gap = T_wc.t - near.t
    if view == "initial" and inverse_kinematics(mount, s.T_wc_desired) is None:  # both beyond reach
        gap = gap + s.T_wc_desired.t - beyond_reach(mount, s.T_wc_desired, prefer)[3].t
    at_limit = f" ({', '.join(binding)} at the end of its range there)" if binding else ""
    fix = "move the view nearer the arm's base or change its orientation"
    for share in BASE_MOVES:  # the base moved along the gap, past it into the workspace
        moved = replace(mount, T_wb=Pose(mount.T_wb.R, mount.T_wb.t + share * gap))
        if all(inverse_kinematics(moved, T) is not None for T in views.values()):
            fix = f"robot.base_position = {np.round(moved.T_wb.t, 3).tolist()} reaches both views, or {fix}"
            break
    return InputError(
        view, T_wc.t.tolist(),
        f"a camera pose the {robot.model} reaches with every joint {robot.joint_margin_rad:g} rad inside its "
        f"limits: it is {dp * 1e3:.0f} mm and {np.degrees(dR):.1f} deg from the nearest pose it reaches"
        f"{at_limit}; {fix}",
    )  # fmt: skip


#: Target points whose spread across their line is below this share of the spread along it
#: are on one line: no camera pose follows from their image (rotation about the line is free).
COLLINEAR_TOL = 1e-6


def _check_points(points: Array, field: str) -> None:
    """Distinct points, not all on one line (the episode estimates the target's pose from them)."""
    for i in range(len(points)):
        for j in range(i):
            if np.linalg.norm(points[i] - points[j]) < 1e-6:
                raise InputError(f"{field}[{i}]", points[i].tolist(), f"a point distinct from point {j}")
    spread = np.linalg.svd(points - points.mean(axis=0), compute_uv=False)
    if spread[1] <= COLLINEAR_TOL * spread[0]:
        raise InputError(
            field, points.tolist(), "points not all on one line (no camera pose follows from their image)"
        )


def _target_points(target: _Table) -> tuple[AprilTag | None, Array]:
    """``[target]``'s tag (or ``None``) and its points: ``points`` or ``apriltag``'s corners."""
    if target.has("points") == target.has("apriltag"):
        raise InputError(
            target.field("points"),
            "both points and apriltag" if target.has("points") else None,
            "exactly one of points (a list of points) and apriltag (a tag)",
            missing=not target.has("points"),
        )
    if target.has("points"):
        points = target.points("points")
        _check_points(points, target.field("points"))
        return None, points
    tag = _apriltag(_Table(target.data["apriltag"], target.field("apriltag"), ("family", "id", "size_m")))
    return tag, tag.corners_o()


def _apriltag(table: _Table) -> AprilTag:
    family = check_choice(table.field("family"), table.string("family", "36h11"), tuple(TAG_FAMILIES))
    expected = f"a tag id of family {family}: an integer 0 .. {TAG_FAMILIES[family].count - 1}"
    tag_id = table.integer("id", expected=expected, minimum=0)
    if tag_id >= TAG_FAMILIES[family].count:
        raise InputError(table.field("id"), tag_id, expected)
    return AprilTag(family, tag_id, _positive(table, "size_m", ..., "m"))


def scenario_from_dict(data: Any, *, name: str, source: str, teach: Teacher | None = None) -> Scenario:
    """Parse and validate a scenario from a mapping (a parsed TOML or JSON document); a view
    given as an image is taught by ``teach`` (see :class:`TaughtImage`)."""
    try:
        top = _Table(data, "", TOP_LEVEL_KEYS)
        camera = _camera(top.subtable("camera", required=True))
        target = top.subtable("target", required=True)
        tag, points = _target_points(target)
        T_wo = _pose(target, camera=False)
        sensor = _sensor(top.subtable("sensor", required=False))
        if tag is not None and sensor.marker_radius_m is not None:
            raise InputError(
                "sensor.marker_radius_m", sensor.marker_radius_m, "no marker radius: the target is a tag"
            )
        views = {}
        for view in ("initial", "desired"):
            table = top.subtable(view, required=True)

            def taught(path: Path, field: str = table.field("image")) -> TaughtImage:
                radius = _marker_radius(sensor, points, tag)
                return TaughtImage(field, path, camera, points, T_wo, radius, tag)

            views[view] = _view(table, source, teach, taught)
        T_wc_initial, T_wc_desired = views["initial"], views["desired"]
        constraints = _constraints(top.subtable("constraints", required=False), camera)
        planner = top.subtable("planner", required=False) or _Table({}, "planner", PLANNER_KEYS)
        step = planner.number("step", DEFAULT_STEP, check=lambda x: x > 0.0, expected="a positive step gamma")
        replan = None
        if planner.has("replan_period_s"):
            replan = _positive(planner, "replan_period_s", 1.0, "s")
        method = check_choice(
            planner.field("method"), planner.string("method", DEFAULT_METHOD), PLANNER_METHODS
        )
        smoothing = planner.number(
            "smoothing", DEFAULT_SMOOTHING, check=lambda x: 0.0 < x <= 1.0, expected="a progress in (0, 1]"
        )
        rotation = check_choice(
            planner.field("rotation"), planner.string("rotation", "geodesic"), PLANNER_ROTATIONS
        )
        servo = _servo(top.subtable("servo", required=False))
        robot = _robot(top.subtable("robot", required=False))
        cbf = _cbf(top.subtable("cbf", required=False))
        vpc = _vpc(top.subtable("vpc", required=False))
        scenario = Scenario(
            name=top.string("name", name),
            description=top.string("description", ""),
            camera=camera,
            target_points=points,
            T_wo=T_wo,
            T_wc_initial=T_wc_initial,
            T_wc_desired=T_wc_desired,
            constraints=constraints,
            step=step,
            source=source,
            servo=servo,
            sensor=sensor,
            replan_period_s=replan,
            planner_method=method,
            smoothing=smoothing,
            planner_rotation=rotation,
            robot=robot,
            cbf=cbf,
            vpc=vpc,
            apriltag=tag,
        )
        _check_views(scenario)
        return _with_arm_configuration(scenario)
    except InputError as e:
        raise e.with_source(source) from None


# --------------------------------------------------------------------------- files


def _parse_file(path: Path) -> Any:
    suffix = path.suffix.lower()
    if suffix not in (".toml", ".json"):
        raise InputError("SCENARIO", str(path), "a .toml or .json file or a built-in scenario name")
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as e:
        raise InputError("SCENARIO", str(path), f"a readable file ({e.strerror or e})") from None
    except UnicodeDecodeError:
        raise InputError("SCENARIO", str(path), "a UTF-8 text file") from None
    try:
        if suffix == ".toml":
            return tomllib.loads(text)
        return json.loads(text)  # NaN/Infinity parse, and are refused field by field
    except (tomllib.TOMLDecodeError, json.JSONDecodeError, ValueError) as e:
        raise InputError("file", path.name, f"valid {suffix[1:].upper()} ({e})", source=str(path)) from None


def builtin_scenarios() -> dict[str, str]:
    """Built-in scenario names and their one-line descriptions."""
    out = {}
    for entry in sorted(resources.files("vsplan.scenarios").iterdir(), key=lambda p: p.name):
        if entry.name.endswith(".toml"):
            data = tomllib.loads(entry.read_text(encoding="utf-8"))
            out[entry.name[: -len(".toml")]] = data.get("description", "")
    return out


def builtin_text(
    name: str, field: str = "SCENARIO", expected: str = "a scenario file or a built-in scenario name"
) -> str:
    """The TOML text of the built-in scenario ``name``, or :class:`InputError` naming ``field``
    (with the closest built-in name suggested)."""
    resource = resources.files("vsplan.scenarios") / f"{name}.toml"
    if not resource.is_file():
        names = tuple(builtin_scenarios())
        raise InputError(
            field,
            name,
            f"{expected}{did_you_mean(name, names)} ({', '.join(names)})",
        )
    return resource.read_text(encoding="utf-8")


def load_scenario(
    spec: str | Path, overrides: Mapping[str, Any] | None = None, teach: Teacher | None = None
) -> Scenario:
    """A scenario from a file path (``.toml`` or ``.json``) or a built-in name (``"paper"``).
    A view given as an image needs ``teach`` (:func:`vsplan_sim.teach.load_scenario` passes the
    simulator's).

    ``overrides`` maps dotted fields to values, e.g. ``{"sensor.noise_px": 0.5}``; they are set
    in the file's contents before validation, so they are checked like the file itself.
    """
    path = Path(spec)
    if path.suffix.lower() in (".toml", ".json") or path.exists():
        if not path.exists():
            raise InputError(
                "SCENARIO",
                str(spec),
                f"an existing scenario file or a built-in scenario name ({', '.join(builtin_scenarios())})",
            )
        data, name, source = _parse_file(path), path.stem, str(path)
    else:
        name = str(spec)
        data, source = tomllib.loads(builtin_text(name)), f"builtin:{name}"
    return scenario_from_dict(
        _with_overrides(data, overrides or {}, source), name=name, source=source, teach=teach
    )


def _with_overrides(data: Any, overrides: Mapping[str, Any], source: str) -> Any:
    if not overrides:
        return data
    if not isinstance(data, Mapping):
        return data  # refused with a clear message by scenario_from_dict
    out = {k: dict(v) if isinstance(v, Mapping) else v for k, v in data.items()}
    for field, value in overrides.items():
        *tables, key = field.split(".")
        if len(tables) != 1 or not key:
            raise InputError("--sweep", field, "a field TABLE.KEY, e.g. sensor.noise_px", source=source)
        table = out.setdefault(tables[0], {})
        if not isinstance(table, dict):
            raise InputError(tables[0], table, "a table", source=source)
        table[key] = value
    return out


# --------------------------------------------------------------------------- writing


def toml_value(value: Any) -> str:
    """``value`` (a number, string, list or inline table) written as a TOML value."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, float | np.floating):
        return repr(float(value))
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string
    if isinstance(value, list | tuple | np.ndarray):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, Mapping):  # an inline table, e.g. [target] apriltag
        return "{" + ", ".join(f"{k} = {toml_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(f"cannot write {type(value).__name__} to TOML")


def scenario_to_toml(data: Mapping[str, Any]) -> str:
    """TOML text of a scenario mapping (top-level keys, then one level of tables)."""
    lines = [f"{k} = {toml_value(v)}" for k, v in data.items() if not isinstance(v, Mapping)]
    for name, table in data.items():
        if isinstance(table, Mapping):
            lines += ["", f"[{name}]", *(f"{k} = {toml_value(v)}" for k, v in table.items())]
    return "\n".join(lines) + "\n"
