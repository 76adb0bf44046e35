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
    [faults]                       # optional, all off by default, see FaultSettings
    [sensor]                       # optional, see SensorSettings
    [robot]                        # optional: an arm carrying the camera, see vsplan.settings.robot
    [cbf], [vpc]                   # optional: the online controllers, see vsplan.settings.controllers

An orientation is exactly one of ``rotvec`` (u*theta), ``rpy`` (R = Rz(yaw) Ry(pitch)
Rx(roll)), ``quat_wxyz`` or, for cameras, ``look_at`` (a world point on the optical axis) with an
optional ``up`` (the world direction that appears up in the image, default +z). The target's
orientation defaults to the identity. Unknown keys are errors that name them.

Every problem with the input raises :class:`~vsplan.errors.InputError` naming the file, the
field, the value and what was expected.

The tables' records are :mod:`vsplan.settings.records` (handed on here), read by
:mod:`vsplan.settings.reader`; this module loads files and built-ins, checks an arm's joints and
reach once the tables are read (its kinematics, :mod:`vsplan.robot`), and writes TOML.
"""

from __future__ import annotations

import json
import tomllib
from collections.abc import Mapping
from dataclasses import fields, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vsplan.constraints.registry import constraint_settings
from vsplan.controllers.registry import plugin_settings
from vsplan.errors import DependencyError, InputError, check_choice, did_you_mean
from vsplan.poses import Pose
from vsplan.robot.ik import POSE_CHECK_TOL, beyond_reach, inverse_kinematics, pose_error, reach_pose
from vsplan.robot.mount import ArmMount
from vsplan.robot.panda import ROBOT_MODELS
from vsplan.settings.fields import Table, read_settings
from vsplan.settings.reader import parse_scenario
from vsplan.settings.records import (
    SENSOR_TYPES,
    TABLE_KEYS,
    TOP_LEVEL_KEYS,
    ConstraintSettings,
    FaultSettings,
    Scenario,
    SensorSettings,
    ServoSettings,
    TaughtImage,
    Teacher,
    depth_error_bound,
)
from vsplan.settings.robot import ROBOT_KEYS, RobotSettings

__all__ = [
    "SENSOR_TYPES",
    "TABLE_KEYS",
    "TOP_LEVEL_KEYS",
    "ConstraintSettings",
    "FaultSettings",
    "RobotSettings",
    "Scenario",
    "SensorSettings",
    "ServoSettings",
    "TaughtImage",
    "arm_mount",
    "builtin_scenarios",
    "builtin_text",
    "depth_error_bound",
    "load_scenario",
    "scenario_from_dict",
    "scenario_to_toml",
    "toml_value",
]

Array = NDArray[np.float64]


def arm_mount(robot: RobotSettings) -> ArmMount | None:
    """The arm of a ``[robot]`` table and where it carries the camera; ``None`` for the free camera."""
    if not robot.is_arm:
        return None
    return ArmMount(ROBOT_MODELS[robot.model], robot.T_wb, robot.T_fc, robot.joint_margin_rad)


def _with_arm(s: Scenario, data: Any) -> Scenario:
    """``s`` with its arm checked against the arm's chain (its name, the joints of ``q_initial``
    within their limits) and both views reached (:func:`_with_arm_configuration`); ``data`` is
    the scenario's mapping, whose ``[robot]`` table the parser has read but for its joints."""
    if not s.robot.is_arm:
        return s
    table = Table(data["robot"], "robot", ROBOT_KEYS)
    model = check_choice(table.field("model"), s.robot.model, ("free", *ROBOT_MODELS))
    arm, q = ROBOT_MODELS[model], None
    if table.has("q_initial"):
        q = table.vector("q_initial", arm.dof, what="joint angles [rad]")
        for j in range(arm.dof):
            if not arm.q_min[j] <= q[j] <= arm.q_max[j]:
                raise InputError(
                    f"{table.field('q_initial')}[{j}]", float(q[j]),
                    f"{arm.joint_names[j]} within its limits [{arm.q_min[j]}, {arm.q_max[j]}] rad",
                )  # fmt: skip
    return _with_arm_configuration(replace(s, robot=replace(s.robot, q_initial=q)))


def _with_arm_configuration(s: Scenario) -> Scenario:
    """An arm scenario with its initial configuration resolved, once both views are checked
    reachable (see :mod:`vsplan.settings.robot`)."""
    robot = s.robot
    mount = arm_mount(robot)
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
    robot, mount = s.robot, arm_mount(s.robot)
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


def scenario_from_dict(data: Any, *, name: str, source: str, teach: Teacher | None = None) -> Scenario:
    """Parse and validate a scenario from a mapping (a parsed TOML or JSON document): its tables
    (:func:`vsplan.settings.reader.parse_scenario`; a view given as an image is taught by
    ``teach``, see :class:`TaughtImage`), the tables of plug-in controllers and constraint kinds
    (:func:`vsplan.controllers.plugin_settings`,
    :func:`vsplan.constraints.registry.constraint_settings`), then an arm's joints and reach.
    Every error is an :class:`InputError` naming ``source``, the field, the value and what was
    expected."""
    try:
        own, controllers, constraints = _plugin_tables(data)
        scenario = parse_scenario(own, name=name, source=source, teach=teach)
        plugins = replace(scenario, controller_settings=controllers, constraint_settings=constraints)
        return _with_arm(plugins, data)
    except InputError as e:
        raise e.with_source(source) from None


def _plugin_tables(data: Any) -> tuple[Any, dict[str, Any], dict[str, Any]]:
    """``data`` without the tables of plug-ins, and those tables read into their settings: the
    controllers', the constraint kinds' (a table of a plug-in not installed stays, and is refused
    as unknown)."""
    if not isinstance(data, Mapping):
        return data, {}, {}
    controllers, constraints = plugin_settings(), constraint_settings()
    if clash := sorted(controllers.keys() & constraints.keys()):
        raise DependencyError(f"a controller and a constraint kind are both registered as {clash[0]!r}")
    laws, kinds = _read_tables(data, controllers), _read_tables(data, constraints)
    own = {k: v for k, v in data.items() if k not in laws and k not in kinds}
    return own, laws, kinds


def _read_tables(data: Mapping[str, Any], tables: Mapping[str, type]) -> dict[str, Any]:
    """The tables of ``tables`` (name -> settings dataclass) that ``data`` gives, read."""
    out = {}
    for name, cls in tables.items():
        if name in data:
            out[name] = read_settings(Table(data[name], name, tuple(f.name for f in fields(cls))), cls)
    return out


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
