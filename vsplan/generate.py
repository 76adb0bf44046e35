"""Seeded random scenarios that span the hard cases: large rotations, oblique views, distances.

Scenario ``k`` of seed ``S`` depends only on ``(S, k)``, so the same seed gives the same files
whatever their number. Each scenario has a category, cycling over:

- ``large_rotation``: the desired camera is rolled by 1.5 to 3.1 rad relative to the initial one;
- ``oblique``: one of the two views is 45 to 70 degrees off the target's normal;
- ``distance``: the two views are at very different distances (ratio 1.8 to 2.8), the near one
  close enough for the target to fill much of the image.

Otherwise views are up to 40 degrees off the normal, 0.9 to 1.8 m away (for a 1000 px focal
length; distances scale with it), rolled by up to 0.8 rad, aimed within 5 cm of the target.

With ``robot="panda"`` the scenarios are eye-in-hand on a Panda standing at the world origin
(:mod:`vsplan.robot`): a target of 4 to 6 points (planar or raised, up to 0.24 m across) lies on
the table (z = 0) 0.35 to 0.65 m in front of the arm, the camera (fx 500 to 800 px) looks at it
from 0.28 to 0.5 m, up to 35 degrees off the vertical, with the same three categories (rolls of
1.5 to 3.0 rad, one view 40 to 55 degrees off, distances in a ratio of 1.5 to 1.9); both views
must be reachable with the joints ``joint_margin_rad`` inside their limits (the loader checks it).

With ``robot="rail"`` the free camera rides a rail: both views on a line parallel to x at 1.2 to
2.0 m from the target (for a 1000 px focal length), 1.0 to 2.5 m apart, aimed within 10 cm of
the target's centre, the initial view rolled by up to 0.3 rad and the desired one by up to 2
rad; a workspace box keeps the camera centre within 1 cm of the chord, and ``[planner]
rotation = "adapt"`` lets the planner turn the camera where the paper's geodesic has no
feasible position (:mod:`vsplan.planning.adapt`).

With ``robot="varied"`` the free camera's scenarios vary what the others keep fixed: the image
size (:data:`VARIED_SIZES`, landscape and portrait), a focal length of 800 to 1200 px per 512 px
of the image's shorter side with ``fy`` within 8 % of ``fx``, a principal point up to 6 % of the
image off its centre, and a planar target (4 to 6 points on the target's plane) in every other
scenario; the three categories and views as for the free camera (distances scale with ``fx``).

Every scenario is valid by construction, checked by the same loader as any file (every point in
front of both cameras and inside the margin), and its markers are clear of each other in both
images (a detector could not tell merged markers apart).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from vsplan.errors import InputError, VsplanError, check_choice
from vsplan.io import atomic_write
from vsplan.robot import ROBOT_MODELS
from vsplan.rotations import exp_so3, log_so3, look_at
from vsplan.scenario import scenario_from_dict, scenario_to_toml
from vsplan.settings.records import Scenario

__all__ = ["CATEGORIES", "ROBOT_FAMILIES", "VARIED_SIZES", "random_scenario", "write_random_scenarios"]

#: What :func:`random_scenario` draws for: the free camera, its varied cameras, a rail, an arm.
ROBOT_FAMILIES = ("free", "varied", "rail", *ROBOT_MODELS)

Array = NDArray[np.float64]

CATEGORIES = ("large_rotation", "oblique", "distance")
MAX_TRIES = 10_000
#: Extra margin the random views keep beyond the scenario margin [px].
VIEW_MARGIN_PX = 8.0


def _target(rng: np.random.Generator, planar: bool = False) -> Array:
    """4 to 6 points, at least 0.12 m apart, in a 0.6 x 0.6 x 0.15 m box: not coplanar, or
    (``planar``) all on the target's plane z = 0 and not collinear."""
    n = int(rng.integers(4, 7))
    while True:
        xy = rng.uniform(-0.3, 0.3, (n, 2))
        points = np.column_stack([xy, np.zeros(n) if planar else rng.uniform(0.0, 0.15, n)])
        gaps = np.linalg.norm(points[:, None] - points[None], axis=-1) + np.eye(n)
        spread = np.linalg.svd(points - points.mean(axis=0), compute_uv=False)[1 if planar else 2]
        if gaps.min() >= 0.12 and spread > 0.02:
            return np.round(points, 4)


@dataclass(frozen=True)
class _ViewRanges:
    """The ranges views are drawn from: angle off the target's normal [deg], distance [m] (for
    a 1000 px focal length, scaled), the two rolls' range [rad], and per category the large
    roll [rad], the oblique angle [deg], the near distance [m] and the distance ratio."""

    angle: float
    distance: tuple[float, float]
    roll: float
    large_roll: tuple[float, float]
    oblique: tuple[float, float]
    near: tuple[float, float]
    ratio: tuple[float, float]


FREE_VIEWS = _ViewRanges(40.0, (0.9, 1.8), 0.8, (1.5, 3.1), (45.0, 70.0), (0.75, 1.0), (1.8, 2.8))
ARM_VIEWS = _ViewRanges(35.0, (0.28, 0.5), 0.8, (1.5, 3.0), (40.0, 55.0), (0.25, 0.3), (1.5, 1.9))


def _views(
    rng: np.random.Generator, category: str, r: _ViewRanges, scale: float = 1.0
) -> tuple[Array, Array, Array]:
    """The two views' angles off the normal [rad], distances [m] and rolls [rad] of ``category``."""
    angles = rng.uniform(0.0, np.radians(r.angle), 2)
    distances = rng.uniform(*r.distance, 2) * scale
    rolls = rng.uniform(-r.roll, r.roll, 2)
    if category == "large_rotation":
        rolls[1] = rolls[0] + rng.choice([-1.0, 1.0]) * rng.uniform(*r.large_roll)
    elif category == "oblique":
        angles[int(rng.integers(2))] = rng.uniform(*np.radians(r.oblique))
    else:
        near = rng.uniform(*r.near) * scale
        distances = np.array([near, near * rng.uniform(*r.ratio)])[rng.permutation(2)]
    return angles, distances, rolls


def _view(rng: np.random.Generator, centre: Array, angle: float, distance: float, roll: float) -> dict:
    """A camera ``distance`` [m] from ``centre``, ``angle`` [rad] off the target normal (-y)."""
    azimuth = rng.uniform(-np.pi, np.pi)
    direction = np.array([np.sin(angle) * np.cos(azimuth), -np.cos(angle), np.sin(angle) * np.sin(azimuth)])
    position = centre + distance * direction
    aim = centre + rng.uniform(-0.05, 0.05, 3)
    R = look_at(position, aim) @ exp_so3([0.0, 0.0, roll])
    return {"position": np.round(position, 4).tolist(), "rotvec": np.round(log_so3(R), 6).tolist()}


#: Image sizes (width, height) [px] of the ``varied`` scenarios.
VARIED_SIZES = ((640, 480), (320, 240), (1280, 720), (800, 600), (480, 640), (1024, 768))


def _camera_and_target(
    rng: np.random.Generator, index: int = 0, varied: bool = False
) -> tuple[float, dict, Array]:
    """The free camera's scenes (scenario ``index``): the focal length that scales the views'
    distances [px, for a 512 px shorter side], the file's ``camera`` and ``target`` tables, and
    the target's centre in the world [m] (it faces -y)."""
    fx = float(np.round(rng.uniform(800.0, 1200.0), 1))
    camera = {"width": 512, "height": 512, "fx": fx, "fy": fx, "cx": 256.0, "cy": 256.0}
    if varied:
        width, height = VARIED_SIZES[int(rng.integers(len(VARIED_SIZES)))]
        f = fx * min(width, height) / 512.0
        off = rng.uniform(-0.06, 0.06, 2) * (width, height)
        camera = {
            "width": width, "height": height, "fx": round(f, 1), "fy": round(f * rng.uniform(0.92, 1.08), 1),
            "cx": round(width / 2 + off[0], 1), "cy": round(height / 2 + off[1], 1),
        }  # fmt: skip
    points = _target(rng, planar=varied and index % 2 == 1)
    centre = points.mean(axis=0) @ exp_so3([np.pi / 2, 0.0, 0.0]).T
    target = {"points": points.tolist(), "position": [0.0, 0.0, 0.0], "rotvec": [np.pi / 2, 0.0, 0.0]}
    return fx, {"camera": camera, "target": target}, centre


def _draw(rng: np.random.Generator, category: str, index: int = 0, varied: bool = False) -> dict:
    fx, scene, centre = _camera_and_target(rng, index, varied)
    angles, distances, rolls = _views(rng, category, FREE_VIEWS, fx / 1000.0)
    return {
        **scene,
        "initial": _view(rng, centre, angles[0], distances[0], rolls[0]),
        "desired": _view(rng, centre, angles[1], distances[1], rolls[1]),
    }


#: Random rails: distance of the rail from the target [m] (for a 1000 px focal length, scaled),
#: its length [m] and the desired view's roll about its optical axis [rad].
RAIL_DISTANCE = (1.2, 2.0)
RAIL_LENGTH = (1.0, 2.5)
RAIL_ROLL = 2.0
#: How far the camera centre may leave a random rail's chord [m] (the workspace box).
RAIL_HALF_WIDTH = 0.01


def _draw_rail(rng: np.random.Generator) -> dict:
    fx, scene, centre = _camera_and_target(rng)
    y = centre[1] - rng.uniform(*RAIL_DISTANCE) * fx / 1000.0
    x0 = centre[0] + rng.uniform(-0.3, 0.3)
    x1 = x0 + rng.choice([-1.0, 1.0]) * rng.uniform(*RAIL_LENGTH)
    ends = [np.array([x, y, centre[2]]) for x in (x0, x1)]
    rolls = (rng.uniform(-0.3, 0.3), rng.uniform(-RAIL_ROLL, RAIL_ROLL))
    views = []
    for position, roll in zip(ends, rolls, strict=True):
        R = look_at(position, centre + rng.uniform(-0.1, 0.1, 3)) @ exp_so3([0.0, 0.0, roll])
        views.append({"position": np.round(position, 4).tolist(), "rotvec": np.round(log_so3(R), 6).tolist()})
    lo, hi = np.minimum(*ends) - RAIL_HALF_WIDTH, np.maximum(*ends) + RAIL_HALF_WIDTH
    return {
        **scene,
        "initial": views[0],
        "desired": views[1],
        "constraints": {"workspace_min": np.round(lo, 4).tolist(), "workspace_max": np.round(hi, 4).tolist()},
        "planner": {"rotation": "adapt"},
    }


def _arm_target(rng: np.random.Generator) -> Array:
    """4 to 6 points at least 0.06 m apart in a 0.24 x 0.24 m square, planar or with raised points."""
    n = int(rng.integers(4, 7))
    height = 0.0 if rng.random() < 0.3 else 0.06
    while True:
        points = np.column_stack([rng.uniform(-0.12, 0.12, (n, 2)), rng.uniform(0.0, height, n)])
        gaps = np.linalg.norm(points[:, None] - points[None], axis=-1) + np.eye(n)
        centred = points[:, :2] - points[:, :2].mean(axis=0)
        if gaps.min() >= 0.06 and np.linalg.svd(centred, compute_uv=False)[-1] > 0.03:
            return np.round(points, 4)


def _arm_view(rng: np.random.Generator, centre: Array, angle: float, distance: float, roll: float) -> dict:
    """A camera ``distance`` [m] from ``centre``, ``angle`` [rad] off the vertical, on the arm's side."""
    azimuth = rng.uniform(-np.pi, np.pi)
    direction = np.array([np.sin(angle) * np.cos(azimuth), np.sin(angle) * np.sin(azimuth), np.cos(angle)])
    position = centre + distance * direction
    aim = centre + rng.uniform(-0.02, 0.02, 3)
    R = look_at(position, aim, [1.0, 0.0, 0.0]) @ exp_so3([0.0, 0.0, roll])
    return {"position": np.round(position, 4).tolist(), "rotvec": np.round(log_so3(R), 6).tolist()}


def _draw_arm(rng: np.random.Generator, category: str, robot: str) -> dict:
    fx = float(np.round(rng.uniform(500.0, 800.0), 1))
    camera = {"width": 512, "height": 512, "fx": fx, "fy": fx, "cx": 256.0, "cy": 256.0}
    points = _arm_target(rng)
    position = np.array([rng.uniform(0.35, 0.65), rng.uniform(-0.3, 0.3), 0.0])
    spin = rng.uniform(-np.pi, np.pi)
    centre = position + exp_so3([0.0, 0.0, spin]) @ points.mean(axis=0)
    angles, distances, rolls = _views(rng, category, ARM_VIEWS)
    return {
        "camera": camera,
        "target": {
            "points": points.tolist(),
            "position": np.round(position, 4).tolist(),
            "rotvec": [0.0, 0.0, spin],
        },
        "initial": _arm_view(rng, centre, angles[0], distances[0], rolls[0]),
        "desired": _arm_view(rng, centre, angles[1], distances[1], rolls[1]),
        "robot": {"model": robot},
    }


def _clear(s: Scenario) -> bool:
    """Every point ``VIEW_MARGIN_PX`` inside the margin and markers apart, in both views."""
    for T_wc in (s.T_wc_initial, s.T_wc_desired):
        uv, Z = s.camera.project(s.target_points_world, T_wc)
        if s.camera.margin(uv).min() < s.constraints.margin_px + VIEW_MARGIN_PX:
            return False
        radius_px = s.camera.fx * s.marker_radius_m / Z
        gaps = np.linalg.norm(uv[:, None] - uv[None], axis=-1) + 1e9 * np.eye(len(uv))
        if np.any(gaps < 3.0 * np.maximum(radius_px[:, None], radius_px[None]) + 4.0):
            return False
    return True


def random_scenario(seed: int, index: int, robot: str = "free") -> dict:
    """Scenario ``index`` of ``seed`` as a mapping (the contents of a scenario file), for the
    free camera, the free camera of varied image sizes, calibrations and planar targets
    (``robot="varied"``), a camera on a rail (``robot="rail"``) or eye-in-hand on ``robot``."""
    check_choice("robot", robot, ROBOT_FAMILIES)
    rng = np.random.default_rng([seed, index])
    category = "rail" if robot == "rail" else CATEGORIES[index % len(CATEGORIES)]
    name = f"random_s{seed}_{index:03d}" if robot == "free" else f"random_{robot}_s{seed}_{index:03d}"
    for _ in range(MAX_TRIES):
        if robot in ("free", "varied"):
            data = _draw(rng, category, index, varied=robot == "varied")
        elif robot == "rail":
            data = _draw_rail(rng)
        else:
            data = _draw_arm(rng, category, robot)
        try:
            scenario = scenario_from_dict(data, name=name, source=name)
        except InputError:
            continue
        if _clear(scenario):
            return {"name": name, "description": f"random {category} (seed {seed}, #{index})", **data}
    raise VsplanError(f"no valid {category} scenario in {MAX_TRIES} draws (seed {seed}, #{index})")


def write_random_scenarios(n: int, seed: int, out_dir: str | Path, robot: str = "free") -> list[Path]:
    """Write ``n`` random scenarios of ``seed`` (for ``robot``) as TOML files into ``out_dir``;
    their paths."""
    out_dir = Path(out_dir)
    paths = []
    for index in range(n):
        data = random_scenario(seed, index, robot)
        path = out_dir / f"{data['name']}.toml"
        text = scenario_to_toml(data).encode()
        atomic_write(path, lambda f, text=text: f.write(text))
        paths.append(path)
    return paths
