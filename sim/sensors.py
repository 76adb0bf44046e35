"""Sensors: how the loop measures the features at the camera's current pose.

- :class:`RenderSensor` renders the eye image offscreen and detects the markers in it with
  OpenCV (:mod:`sim.detect`); the pose is estimated from the centroids (:mod:`sim.pose_estimation`),
  which also undoes the spheres' image bias.
- :class:`ProjectionSensor` replaces render and detection by the analytic projection of the
  target points: for large studies. A point behind the camera or outside the image is missing.
- :class:`NoisySensor` adds seeded Gaussian pixel noise to either.

Both return a :class:`~sim.detect.Detection` from ``measure`` and ``(T_co, uv)`` from
``estimate``, ``uv`` being the features the controller uses (the projections of the points).
"""

from __future__ import annotations

import time
from typing import Protocol

import mujoco
import numpy as np
from numpy.typing import NDArray

from sim.detect import Detection, MarkerDetector
from sim.motion import CameraRig
from sim.pose_estimation import estimate_pose
from sim.render import SceneRenderer
from sim.scene import Scene
from vsplan.poses import Pose

__all__ = ["NoisySensor", "ProjectionSensor", "RenderSensor", "Sensor", "make_sensor"]

Array = NDArray[np.float64]


class Sensor(Protocol):
    name: str
    image: NDArray[np.uint8] | None  # the last image, if the sensor renders one

    def measure(self, timings: dict[str, float]) -> Detection: ...

    def estimate(self, uv: Array, guess: Pose | None) -> tuple[Pose, Array]: ...


class RenderSensor:
    """Render + OpenCV detection (the default)."""

    name = "render"

    def __init__(self, scene: Scene, renderer: SceneRenderer, data: mujoco.MjData) -> None:
        self.scene, self.renderer, self.data = scene, renderer, data
        self.detector = MarkerDetector(scene.marker_rgb)
        self.image: NDArray[np.uint8] | None = None

    def measure(self, timings: dict[str, float]) -> Detection:
        start = time.perf_counter()
        self.image = self.renderer.eye(self.data)
        mid = time.perf_counter()
        detection = self.detector.detect(self.image)
        timings["render"] += mid - start
        timings["detect"] += time.perf_counter() - mid
        return detection

    def estimate(self, uv: Array, guess: Pose | None) -> tuple[Pose, Array]:
        return estimate_pose(self.scene.camera, self.scene.points_o, uv, self.scene.marker_radius, guess)


class ProjectionSensor:
    """The analytic projection at the true camera pose (noise: wrap it in :class:`NoisySensor`)."""

    name = "projection"

    def __init__(self, scene: Scene, rig: CameraRig) -> None:
        self.scene, self.rig = scene, rig
        self.image = None

    def measure(self, timings: dict[str, float]) -> Detection:
        start = time.perf_counter()
        cam = self.scene.camera
        uv, Z = cam.project(self.scene.points_w, self.rig.pose())
        with np.errstate(invalid="ignore"):
            inside = (Z > 0.0) & (cam.margin(uv) >= 0.0)
        missing = tuple(
            None if ok else ("behind the camera" if z <= 0.0 else "outside the image")
            for ok, z in zip(inside, Z, strict=True)
        )
        uv = np.where(inside[:, None], uv, np.nan)
        timings["detect"] += time.perf_counter() - start
        return Detection(uv, np.zeros(len(uv)), missing)

    def estimate(self, uv: Array, guess: Pose | None) -> tuple[Pose, Array]:
        return estimate_pose(self.scene.camera, self.scene.points_o, uv, 0.0, guess)


class NoisySensor:
    """Any sensor with Gaussian noise of ``noise_px`` [px] added to each measured feature."""

    def __init__(self, base: Sensor, noise_px: float, seed: int) -> None:
        self.base, self.noise_px = base, noise_px
        self.rng = np.random.default_rng(seed)
        self.name = base.name

    @property
    def image(self) -> NDArray[np.uint8] | None:
        return self.base.image

    def measure(self, timings: dict[str, float]) -> Detection:
        d = self.base.measure(timings)
        return Detection(d.uv + self.rng.normal(scale=self.noise_px, size=d.uv.shape), d.area_px, d.missing)

    def estimate(self, uv: Array, guess: Pose | None) -> tuple[Pose, Array]:
        return self.base.estimate(uv, guess)


def make_sensor(
    kind: str,
    scene: Scene,
    renderer: SceneRenderer,
    data: mujoco.MjData,
    rig: CameraRig,
    noise_px: float,
    seed: int,
) -> Sensor:
    """The sensor of ``kind`` (``render`` or ``projection``), with pixel noise if ``noise_px > 0``."""
    base: Sensor = (
        ProjectionSensor(scene, rig) if kind == "projection" else RenderSensor(scene, renderer, data)
    )
    return NoisySensor(base, noise_px, seed) if noise_px > 0.0 else base
