"""A starter scenario file (``vsplan new FILE [--robot MODEL]``): every table and every key, with
its default and a line of doc; the required tables active, with values that plan and run as
written, the optional keys commented out. Uncommenting an optional key changes nothing until its
value is changed (its default is the one the reader uses: tested); a key without a default shows
an example and says what leaving it unset means.

The defaults come from the settings themselves (:class:`~vsplan.scenario.ServoSettings`,
:class:`~vsplan.scenario.SensorSettings`, the controllers' and the arm's settings, the
constants of :mod:`vsplan.scenario`), so the file cannot drift from them.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

from vsplan.errors import check_choice
from vsplan.robot.panda import ROBOT_MODELS
from vsplan.scenario import toml_value
from vsplan.settings.controllers import CBFSettings, VPCSettings
from vsplan.settings.records import (
    DEFAULT_CALIBRATION_UNCERTAINTY,
    DEFAULT_DEPTH_MIN_M,
    DEFAULT_DEPTH_UNCERTAINTY,
    DEFAULT_MARGIN_PX,
    DEFAULT_SEPARATION_PX,
    PLANNING_MARGIN_OFFSET_PX,
    FaultSettings,
    PlannerSettings,
    SensorSettings,
    ServoSettings,
)
from vsplan.settings.robot import DEFAULT_HAND_EYE, DEFAULT_JOINT_MARGIN_RAD

__all__ = ["STARTER_ROBOTS", "OptionalKey", "optional_keys", "starter_scenario"]

#: ``--robot`` of ``vsplan new``: the free camera or a built-in arm.
STARTER_ROBOTS = ("free", *ROBOT_MODELS)


@dataclass(frozen=True)
class OptionalKey:
    """One optional key of the starter: ``value`` is its default (``has_default``) or, for a key
    that is unset by default, an example; ``doc`` one line, with the unit."""

    table: str
    key: str
    value: Any
    doc: str
    has_default: bool = True


def _defaults(settings: type) -> dict[str, Any]:
    return {f.name: f.default for f in fields(settings)}


def described(table: str, settings: type) -> list[OptionalKey]:
    """The keys of a table whose fields describe themselves (:func:`vsplan.settings.schema.setting`):
    each with its default, or its example where it is unset by default, and its doc and unit."""
    out = []
    for f in fields(settings):
        meta, unit = f.metadata, f.metadata.get("unit")
        doc = f"{meta['doc']} [{unit}]" if unit else meta["doc"]
        unset = f.default is None
        out.append(
            OptionalKey(table, f.name, meta["example"] if unset else f.default, doc, has_default=not unset)
        )
    return out


def optional_keys(robot: str = "free") -> list[OptionalKey]:
    """Every optional key of a scenario, table by table, as the starter writes them."""
    planning = DEFAULT_MARGIN_PX + PLANNING_MARGIN_OFFSET_PX

    def unset(table: str, key: str, example: Any, doc: str) -> OptionalKey:
        return OptionalKey(table, key, example, doc, has_default=False)

    keys = [
        OptionalKey("constraints", "margin_px", DEFAULT_MARGIN_PX, "every feature this far inside the image [px]"),
        unset("constraints", "margin_u_px", DEFAULT_MARGIN_PX, "left/right margin [px]; unset: margin_px"),
        unset("constraints", "margin_v_px", DEFAULT_MARGIN_PX, "top/bottom margin [px]; unset: margin_px"),
        unset(
            "constraints", "planning_margin_px", planning,
            "the margin the planner keeps, exactly [px]; unset: margin + 2 px + what the uncertainties call for",
        ),
        unset("constraints", "planning_margin_u_px", planning, "its left/right part [px]; unset: planning_margin_px"),
        unset("constraints", "planning_margin_v_px", planning, "its top/bottom part [px]; unset: planning_margin_px"),
        OptionalKey(
            "constraints", "calibration_uncertainty", DEFAULT_CALIBRATION_UNCERTAINTY,
            "how far fx, fy, cx, cy may be off, relative (0.05: 5 %)",
        ),
        OptionalKey(
            "constraints", "depth_uncertainty", DEFAULT_DEPTH_UNCERTAINTY,
            "how far the controller's depths may be off, relative",
        ),
        OptionalKey("constraints", "depth_min_m", DEFAULT_DEPTH_MIN_M, "least depth of every point [m]"),
        unset("constraints", "workspace_min", [-3.0, -3.0, -3.0], "a box for the camera centre [m]; unset: none"),
        unset("constraints", "workspace_max", [3.0, 3.0, 3.0], "its far corner [m], with workspace_min"),
        OptionalKey(
            "constraints", "separation_px", DEFAULT_SEPARATION_PX, "least gap between two markers' images [px]"
        ),
        *described("planner", PlannerSettings),
        *described("servo", ServoSettings),
        *described("faults", FaultSettings),
        *described("sensor", SensorSettings),
        *described("cbf", CBFSettings),
        *described("vpc", VPCSettings),
    ]  # fmt: skip
    return keys + _robot_keys(robot)


def _robot_keys(robot: str) -> list[OptionalKey]:
    """The optional ``[robot]`` keys of an arm (the free camera takes none but ``model``)."""
    if robot == "free":
        return []
    arm = ROBOT_MODELS[robot]
    return [
        OptionalKey("robot", "base_position", [0.0, 0.0, 0.0], "the arm's base in the world [m]"),
        OptionalKey("robot", "base_rotvec", [0.0, 0.0, 0.0], "its orientation (or base_rpy, base_quat_wxyz)"),
        OptionalKey(
            "robot", "hand_eye_position", DEFAULT_HAND_EYE.t.tolist(), "the camera in the flange frame [m]"
        ),
        OptionalKey(
            "robot", "hand_eye_rotvec", [0.0, 0.0, 0.0], "its orientation (or hand_eye_rpy, hand_eye_quat_wxyz)"
        ),
        OptionalKey("robot", "joint_margin_rad", DEFAULT_JOINT_MARGIN_RAD, "every joint this far inside its range"),
        OptionalKey("robot", "plan_joints", True, "plan in joint space where the camera's plan binds a joint"),
        OptionalKey(
            "robot", "q_initial", arm.q_neutral.round(3).tolist(),
            "the initial joints [rad]; unset: inverse kinematics of [initial]", has_default=False,
        ),
    ]  # fmt: skip


#: The camera table of a starter: 512 x 512 px, the principal point at the centre.
_CAMERA = """\
[camera]                  # the pinhole camera [px]
width = 512
height = 512
fx = {f}
fy = {f}
cx = 256.0
cy = 256.0
# skew = 0.0                        # the skew of K [px]

"""

#: The required tables: the paper's camera, a four-point target and two views from which the
#: straight path loses a point (the plan keeps it); for an arm, a tabletop target in its reach.
_FREE_VIEWS = """\
[target]                  # points in the object frame [m] (at least 4, not on one line)
points = [[0.25, 0.25, 0.0], [-0.25, 0.25, 0.0], [-0.25, -0.25, 0.0], [-0.2, -0.2, 0.1]]
position = [0.0, 0.0, 0.0]          # the object frame in the world [m]
rotvec = [1.5707963267948966, 0.0, 0.0]  # its orientation: rotvec, rpy or quat_wxyz
# apriltag = { family = "36h11", id = 7, size_m = 0.16 }  # a tag instead of points

[initial]                 # the camera's initial pose in the world
position = [0.0, -1.5, 0.0]
look_at = [0.0, 0.0, 0.0]           # or rotvec, rpy, quat_wxyz
up = [0.0, 0.0, 1.0]                # the world direction up in the image (look_at only)
# image = "initial.png"             # or taught from an image of the target

[desired]                 # the camera's desired pose, with the keys of [initial]:
#                           position; rotvec, rpy, quat_wxyz or look_at with up; or image
position = [-2.1521, -2.0901, 0.0]
rotvec = [-1.724, -0.1175, -1.2774]
"""

_ARM_VIEWS = """\
[target]                  # points in the object frame [m] (at least 4, not on one line)
points = [[0.08, 0.08, 0.0], [-0.08, 0.08, 0.0], [-0.08, -0.08, 0.0], [-0.06, -0.06, 0.04]]
position = [0.55, 0.0, 0.0]         # the object frame in the world [m], on the table
# rotvec = [0.0, 0.0, 0.0]          # its orientation: rotvec, rpy or quat_wxyz
# apriltag = { family = "36h11", id = 7, size_m = 0.16 }  # a tag instead of points

[initial]                 # the camera's initial pose in the world, where the arm reaches
position = [0.35, 0.25, 0.45]
look_at = [0.55, 0.0, 0.0]          # or rotvec, rpy, quat_wxyz
# up = [0.0, 0.0, 1.0]              # the world direction up in the image (look_at only)
# image = "initial.png"             # or taught from an image of the target

[desired]                 # the camera's desired pose, with the keys of [initial]:
#                           position; rotvec, rpy, quat_wxyz or look_at with up; or image
position = [0.6, -0.05, 0.4]
look_at = [0.56, 0.0, 0.0]
up = [1.0, 1.0, 0.0]
"""


def starter_scenario(name: str, robot: str = "free") -> str:
    """The starter file's text for a scenario called ``name`` on ``robot`` (``free`` or a
    built-in arm, :data:`STARTER_ROBOTS`)."""
    robot = check_choice("--robot", robot, STARTER_ROBOTS)
    where = "the free-flying camera" if robot == "free" else f"a camera on the {robot} arm's flange"
    focal, views = (1000.0, _FREE_VIEWS) if robot == "free" else (700.0, _ARM_VIEWS)
    lines = [
        f"# A vsplan scenario: {where}.",
        "# Lengths in metres, angles in radians, pixels in px, poses in the world frame.",
        "# The commented keys are optional, shown with their defaults.",
        f"name = {toml_value(name)}",
        'description = "my scenario"',
        "",
        _CAMERA.format(f=focal) + views.rstrip("\n"),
    ]
    table = None
    for k in optional_keys(robot):
        if k.table != table:
            table = k.table
            lines += ["", f"[{table}]"]
            if table == "robot":
                lines.append(_commented(f'model = "{robot}"', f"free | {' | '.join(ROBOT_MODELS)}"))
        lines.append(_commented(f"# {k.key} = {toml_value(k.value)}", k.doc))
    if robot == "free":
        models = " | ".join(ROBOT_MODELS)
        lines += [
            "",
            "# [robot]",
            _commented('# model = "free"', f"free | {models}: an arm carries the camera"),
        ]
    return "\n".join(lines) + "\n"


def _commented(assignment: str, doc: str, column: int = 36, width: int = 100) -> str:
    """``assignment`` with ``doc`` as a comment beside it, or above it where the line would be
    wider than ``width``."""
    line = f"{assignment:<{column - 1}} # {doc}"
    return line if len(line) <= width else f"# {doc}:\n{assignment}"
