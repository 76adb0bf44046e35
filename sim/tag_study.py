"""How accurately the AprilTag's corners are found in rendered images: random views of a tag,
each rendered (the detector's frame), detected (:class:`vsplan_sim.apriltag.TagDetector`) and compared
with the analytic projection of the corners (``scripts/bench_apriltag.py``, ``tests/test_apriltag.py``).

A view puts the camera at a distance drawn uniformly from ``distance_m``, at an angle of up to
``max_tilt_deg`` from the tag's normal (azimuth uniform), looking at a point near the tag's centre
and rolled uniformly about its optical axis; views with a corner less than ``margin_px`` inside
the image are drawn again.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from vsplan.camera import Camera
from vsplan.poses import Pose
from vsplan.rotations import exp_so3, look_at
from vsplan.scenario import scenario_from_dict
from vsplan.settings.records import Scenario
from vsplan.target import AprilTag
from vsplan_sim.apriltag import TagDetector, quad_area
from vsplan_sim.render import SceneRenderer
from vsplan_sim.rigs import make_rig
from vsplan_sim.scene import build_scene

__all__ = ["CornerErrors", "corner_errors", "random_views", "tag_scenario"]

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class CornerErrors:
    """Per view: the corner errors ``error_px`` (V, 4) [px] (NaN where the tag was not found),
    the tag's size in the image ``side_px`` (V,) (the square root of its area) and why it was not
    found (``None`` where it was)."""

    error_px: Array
    side_px: Array
    missing: tuple[str | None, ...]

    @property
    def found(self) -> NDArray[np.bool_]:
        return np.array([m is None for m in self.missing])


def tag_scenario(camera: Camera, tag: AprilTag) -> Scenario:
    """A scenario with ``tag`` at the world origin (facing +z) seen by ``camera`` from 1 m."""
    views = {"position": [0.0, 0.0, 1.0], "look_at": [0.0, 0.0, 0.0], "up": [0.0, 1.0, 0.0]}
    data = {
        "camera": {"width": camera.width, "height": camera.height, "fx": camera.fx, "fy": camera.fy,
                   "cx": camera.cx, "cy": camera.cy},
        "target": {"apriltag": tag.as_dict(), "position": [0.0, 0.0, 0.0]},
        "initial": views,
        "desired": {**views, "position": [0.01, 0.0, 1.0]},
        "constraints": {"margin_px": 0.0},
    }  # fmt: skip
    return scenario_from_dict(data, name="tag_study", source="tag_study")


def random_views(
    scenario: Scenario,
    count: int,
    rng: np.random.Generator,
    distance_m: tuple[float, float],
    max_tilt_deg: float = 60.0,
    margin_px: float = 20.0,
) -> list[Pose]:
    """``count`` camera poses ``T_wc`` seeing the tag of ``scenario`` (see the module docstring)."""
    cam, corners = scenario.camera, scenario.target_points_world
    out: list[Pose] = []
    while len(out) < count:
        distance = rng.uniform(*distance_m)
        tilt, azimuth = np.radians(rng.uniform(0.0, max_tilt_deg)), rng.uniform(0.0, 2.0 * np.pi)
        c = distance * np.array([np.sin(tilt) * np.cos(azimuth), np.sin(tilt) * np.sin(azimuth), 0.0])
        c[2] = distance * np.cos(tilt)
        aim = np.append(rng.uniform(-0.3, 0.3, 2) * scenario.apriltag.size_m, 0.0)
        roll = exp_so3(np.array([0.0, 0.0, rng.uniform(-np.pi, np.pi)]))
        T_wc = scenario.T_wo @ Pose(look_at(c, aim, np.array([0.0, 1.0, 0.0])) @ roll, c)
        uv, _ = cam.project(corners, T_wc)
        if uv.min() >= margin_px and np.all(uv <= [cam.width - 1 - margin_px, cam.height - 1 - margin_px]):
            out.append(T_wc)
    return out


def corner_errors(scenario: Scenario, views: list[Pose]) -> CornerErrors:
    """Render the tag of ``scenario`` from each of ``views`` and compare the detected corners with
    their projection."""
    scene = build_scene(scenario)
    data = mujoco.MjData(scene.model)
    rig = make_rig(scene, data, scenario)
    detector = TagDetector(scenario.apriltag)
    errors, sides, missing = [], [], []
    with SceneRenderer(scene) as renderer:
        for T_wc in views:
            rig.place(T_wc)
            renderer.draw_eye(data)
            detection = detector.detect(renderer.read())
            uv, _ = scenario.camera.project(scenario.target_points_world, T_wc)
            errors.append(np.linalg.norm(detection.uv - uv, axis=1))
            sides.append(np.sqrt(quad_area(uv)))
            missing.append(detection.missing[0])
    return CornerErrors(np.array(errors), np.array(sides), tuple(missing))
