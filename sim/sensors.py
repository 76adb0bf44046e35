"""Sensors: how the loop measures the features at the camera's current pose.

- :class:`RenderSensor` renders the eye image offscreen and detects the markers in it with
  OpenCV (:mod:`sim.detect`). Its centroids are the centres of the spheres' images, so pose
  estimation undoes that bias with ``marker_radius``.
- :class:`ProjectionSensor` replaces render and detection by the analytic projection of the
  target points: for large studies. A point behind the camera or outside the image is missing.
- :class:`FaultySensor` adds seeded faults to either: Gaussian pixel noise and lost frames.

A sensor returns a :class:`~sim.detect.Detection` in pixels; pose estimation and tracking are the
controller's side (:mod:`sim.tracking`), done with the controller's camera model.
"""

from __future__ import annotations

import time
from typing import Protocol

import mujoco
import numpy as np
from numpy.typing import NDArray

from sim.detect import Detection, MarkerDetector
from sim.motion import CameraRig
from sim.render import SceneRenderer
from sim.scene import Scene
from vsplan.scenario import SensorSettings

__all__ = ["FaultySensor", "ProjectionSensor", "RenderSensor", "Sensor", "make_sensor"]

Array = NDArray[np.float64]


class Sensor(Protocol):
    name: str
    marker_radius: float  # radius [m] of the markers whose image centres the sensor reports (0: points)
    image: NDArray[np.uint8] | None  # the last image, if the sensor renders one

    def measure(self, timings: dict[str, float]) -> Detection: ...


class RenderSensor:
    """Render + OpenCV detection (the default)."""

    name = "render"

    def __init__(self, scene: Scene, renderer: SceneRenderer, data: mujoco.MjData) -> None:
        self.renderer, self.data = renderer, data
        self.detector = MarkerDetector(scene.marker_rgb)
        self.marker_radius = scene.marker_radius
        self.image: NDArray[np.uint8] | None = None

    def measure(self, timings: dict[str, float]) -> Detection:
        start = time.perf_counter()
        self.image = self.renderer.eye(self.data)
        mid = time.perf_counter()
        detection = self.detector.detect(self.image)
        timings["render"] += mid - start
        timings["detect"] += time.perf_counter() - mid
        return detection


class ProjectionSensor:
    """The analytic projection of the target points at the true camera pose."""

    name = "projection"
    marker_radius = 0.0
    image = None

    def __init__(self, scene: Scene, rig: CameraRig) -> None:
        self.scene, self.rig = scene, rig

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
        timings["detect"] += time.perf_counter() - start
        return Detection(np.where(inside[:, None], uv, np.nan), np.zeros(len(uv)), missing)


class FaultySensor:
    """Any sensor with Gaussian noise of ``noise_px`` [px] on every feature, and frames lost with
    probability ``drop_rate``; one seeded random stream for both."""

    def __init__(self, base: Sensor, noise_px: float, drop_rate: float, seed: int) -> None:
        self.base, self.noise_px, self.drop_rate = base, noise_px, drop_rate
        self.rng = np.random.default_rng(seed)
        self.name, self.marker_radius = base.name, base.marker_radius

    @property
    def image(self) -> NDArray[np.uint8] | None:
        return self.base.image

    def measure(self, timings: dict[str, float]) -> Detection:
        d = self.base.measure(timings)
        noise = self.rng.normal(scale=self.noise_px, size=d.uv.shape) if self.noise_px > 0.0 else 0.0
        if self.drop_rate > 0.0 and self.rng.random() < self.drop_rate:
            n = len(d.uv)
            return Detection(np.full((n, 2), np.nan), np.zeros(n), ("frame lost",) * n)
        return Detection(d.uv + noise, d.area_px, d.missing)


def make_sensor(
    kind: str,
    settings: SensorSettings,
    scene: Scene,
    renderer: SceneRenderer,
    data: mujoco.MjData,
    rig: CameraRig,
) -> Sensor:
    """The sensor of ``kind`` (``render`` or ``projection``) with the faults of ``settings``."""
    base: Sensor = (
        ProjectionSensor(scene, rig) if kind == "projection" else RenderSensor(scene, renderer, data)
    )
    if settings.noise_px > 0.0 or settings.drop_rate > 0.0:
        return FaultySensor(base, settings.noise_px, settings.drop_rate, settings.seed)
    return base
