"""The reader of a scenario's tables: one parser per table, from a parsed TOML or JSON mapping
to the records of :mod:`vsplan.settings.records`, with the checks that need no arm: every
field's type and range, and the views (points in front, inside the margins, the workspace).
An arm's joints and reach are checked after parsing (:mod:`vsplan.scenario`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vsplan.camera import Camera
from vsplan.errors import InputError, check_choice
from vsplan.poses import Pose, pose_vector
from vsplan.settings.controllers import CBFSettings, VPCSettings
from vsplan.settings.fields import (
    Table,
    read_orientation,
    read_pose,
    read_positive,
    read_settings,
)
from vsplan.settings.limits import check_step_count
from vsplan.settings.margins import default_planning_margin
from vsplan.settings.records import (
    CONSTRAINT_KEYS,
    DEFAULT_CALIBRATION_UNCERTAINTY,
    DEFAULT_DEPTH_MIN_M,
    DEFAULT_DEPTH_UNCERTAINTY,
    DEFAULT_MARGIN_PX,
    DEFAULT_SEPARATION_PX,
    MOVED_KEYS,
    ORIENTATIONS,
    TOP_LEVEL_KEYS,
    ConstraintSettings,
    FaultSettings,
    PlannerSettings,
    Scenario,
    SensorSettings,
    ServoSettings,
    TaughtImage,
    Teacher,
    depth_error_bound,
    marker_radius,
)
from vsplan.settings.robot import DEFAULT_JOINT_MARGIN_RAD, FREE_CAMERA, RobotSettings
from vsplan.target import TAG_FAMILIES, AprilTag

__all__ = [
    "parse_scenario",
]

Array = NDArray[np.float64]


def _view(table: Table, source: str, teach: Teacher | None, taught: Callable[[Path], TaughtImage]) -> Pose:
    """The camera pose of ``[initial]`` or ``[desired]``: given, or taught from its ``image``
    (a path relative to the scenario file) by ``teach``."""
    if not table.has("image"):
        return read_pose(table, camera=True)
    given = [key for key in ("position", *ORIENTATIONS, "up") if table.has(key)]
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


def _camera(table: Table) -> Camera:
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


def _constraints(table: Table | None, camera: Camera) -> ConstraintSettings:
    if table is None:
        table = Table({}, "constraints", CONSTRAINT_KEYS)
    nonneg = {"check": lambda x: x >= 0.0, "expected": "a finite number >= 0 [px]"}
    margin = table.number("margin_px", DEFAULT_MARGIN_PX, **nonneg)
    m_u = table.number("margin_u_px", margin, **nonneg)
    m_v = table.number("margin_v_px", margin, **nonneg)
    planning = table.number("planning_margin_px", None, **nonneg) if table.has("planning_margin_px") else None
    p_u = table.number(
        "planning_margin_u_px",
        default_planning_margin(m_u) if planning is None else planning,
        **nonneg,
    )
    p_v = table.number(
        "planning_margin_v_px",
        default_planning_margin(m_v) if planning is None else planning,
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


def _servo(table: Table | None) -> ServoSettings:
    return ServoSettings() if table is None else read_settings(table, ServoSettings)


def _faults(table: Table | None) -> FaultSettings:
    if table is None:
        return FaultSettings()
    out = read_settings(table, FaultSettings)
    if (out.push_at_s is None) != (out.push_position_m is None):
        missing = "push_position_m" if out.push_position_m is None else "push_at_s"
        raise InputError(table.field(missing), None, "push_at_s and push_position_m together", missing=True)
    return out


def _check_moved(data: Mapping[str, Any]) -> None:
    """A key of :data:`MOVED_KEYS` where it was: an error naming where it is now."""
    for table, keys in MOVED_KEYS.items():
        given = data.get(table)
        if not isinstance(given, Mapping):
            continue
        for key, now in keys.items():
            if key in given:
                raise InputError(
                    f"{table}.{key}",
                    given[key],
                    f"no {key} in [{table}]: it moved to [{now}] (write {now}.{key})",
                )


def _cbf(table: Table | None) -> CBFSettings:
    return CBFSettings() if table is None else read_settings(table, CBFSettings)


def _vpc(table: Table | None) -> VPCSettings:
    return VPCSettings() if table is None else read_settings(table, VPCSettings)


def _sensor(table: Table | None) -> SensorSettings:
    return SensorSettings() if table is None else read_settings(table, SensorSettings)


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


def _robot(table: Table | None) -> RobotSettings:
    if table is None:
        return FREE_CAMERA
    model = table.string("model", "free")  # an arm's name is checked with its chain (vsplan.scenario)
    if model == "free":
        for key in table.data:
            if key != "model":
                raise InputError(
                    table.field(key), table.data[key], f"no {key} for the free camera (robot.model = 'free')"
                )
        return FREE_CAMERA
    T_wb = Pose(
        read_orientation(table, np.zeros(3), camera=False, prefix="base_"),
        table.vector("base_position", 3, np.zeros(3)),
    )
    default_t = FREE_CAMERA.T_fc.t
    T_fc = Pose(
        read_orientation(table, default_t, camera=False, prefix="hand_eye_"),
        table.vector("hand_eye_position", 3, default_t),
    )
    margin = table.number(
        "joint_margin_rad", DEFAULT_JOINT_MARGIN_RAD, check=lambda x: 0.0 <= x < 0.5,
        expected="a joint margin in [0, 0.5) [rad]",
    )  # fmt: skip
    plan_joints = table.raw("plan_joints", "true or false", True)
    if not isinstance(plan_joints, bool):
        raise InputError(table.field("plan_joints"), plan_joints, "true or false")
    return RobotSettings(model, T_wb, T_fc, None, margin, plan_joints)  # q_initial: after parsing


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


def _target_points(target: Table) -> tuple[AprilTag | None, Array]:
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
    tag = _apriltag(Table(target.data["apriltag"], target.field("apriltag"), ("family", "id", "size_m")))
    return tag, tag.corners_o()


def _apriltag(table: Table) -> AprilTag:
    family = check_choice(table.field("family"), table.string("family", "36h11"), tuple(TAG_FAMILIES))
    expected = f"a tag id of family {family}: an integer 0 .. {TAG_FAMILIES[family].count - 1}"
    tag_id = table.integer("id", expected=expected, minimum=0)
    if tag_id >= TAG_FAMILIES[family].count:
        raise InputError(table.field("id"), tag_id, expected)
    return AprilTag(family, tag_id, read_positive(table, "size_m", ..., "m"))


def parse_scenario(data: Any, *, name: str, source: str, teach: Teacher | None = None) -> Scenario:
    """The tables of a scenario from a mapping (a parsed TOML or JSON document), each field and
    the views checked (:class:`InputError` naming the field, without the file: the caller adds
    it); a view given as an image is taught by ``teach`` (see :class:`TaughtImage`). An arm's
    ``q_initial`` is left ``None``: its joints are read and checked with its chain, after parsing
    (:func:`vsplan.scenario.scenario_from_dict`)."""
    if isinstance(data, Mapping):
        _check_moved(data)
    top = Table(data, "", TOP_LEVEL_KEYS)
    camera = _camera(top.subtable("camera", required=True))
    target = top.subtable("target", required=True)
    tag, points = _target_points(target)
    T_wo = read_pose(target, camera=False)
    sensor = _sensor(top.subtable("sensor", required=False))
    if tag is not None and sensor.marker_radius_m is not None:
        raise InputError(
            "sensor.marker_radius_m", sensor.marker_radius_m, "no marker radius: the target is a tag"
        )
    views = {}
    for view in ("initial", "desired"):
        table = top.subtable(view, required=True)

        def taught(path: Path, field: str = table.field("image")) -> TaughtImage:
            radius = marker_radius(sensor, points, tag)
            return TaughtImage(field, path, camera, points, T_wo, radius, tag)

        views[view] = _view(table, source, teach, taught)
    T_wc_initial, T_wc_desired = views["initial"], views["desired"]
    constraints = _constraints(top.subtable("constraints", required=False), camera)
    table = top.subtable("planner", required=False)
    planner = PlannerSettings() if table is None else read_settings(table, PlannerSettings)
    step, replan, method = planner.step, planner.replan_period_s, planner.method
    smoothing, rotation = planner.smoothing, planner.rotation
    servo = _servo(top.subtable("servo", required=False))
    faults = _faults(top.subtable("faults", required=False))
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
        faults=faults,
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
    return scenario
