"""Sensors: how the loop measures the features at the camera's current pose.

- :class:`RenderSensor` renders the eye image offscreen and detects the markers in it with
  OpenCV (:mod:`vsplan_sim.detect`), in regions of interest around where they were last seen
  (:class:`~vsplan_sim.detect.TrackingDetector`: the whole image's answer, found faster); an
  AprilTag's corners likewise in a window around them (:class:`vsplan_sim.apriltag.TagDetector`). Its
  centroids are the centres of the spheres' images, so pose estimation undoes that bias with
  ``marker_radius``.
- :class:`ProjectionSensor` replaces render and detection by the analytic projection of the
  target points at the true pose, a perfect detector: for large studies. It loses a marker by
  the detector's border rule (:func:`vsplan_sim.detect.border_loss`), from the exact image of its
  sphere: clipped when that image reaches the border pixels, not found outside the image. It
  does not model markers hiding each other (the detector reports them merged). An AprilTag's
  corners (:mod:`vsplan_sim.apriltag`) are lost all together when one is lost by that rule.
- :class:`FaultySensor` adds seeded faults to either: Gaussian pixel noise and lost frames.

Sensors register under the entry points ``vsplan.sensors`` (the built-ins in vsplan's
``pyproject.toml``) as a factory ``(scene, renderer, data, rig) -> Sensor``; a plug-in's is
``[sensor] type`` and ``--sensor`` by its name, with the faults added as to the built-ins.

A sensor returns a :class:`~vsplan_sim.detect.Detection` in pixels; pose estimation and tracking are the
controller's side (:mod:`vsplan_sim.tracking`), done with the controller's camera model.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from typing import Protocol

import mujoco
import numpy as np
from numpy.typing import NDArray

from vsplan.errors import DependencyError, check_choice
from vsplan.plugins import SENSOR_GROUP, names_of, registered
from vsplan.settings.records import SensorSettings
from vsplan.target import AprilTag
from vsplan_sim.apriltag import TagDetector
from vsplan_sim.detect import (
    Detection,
    MarkerDetector,
    TrackingDetector,
    border_loss,
    opencv_one_thread,
    sphere_image_bounds,
)
from vsplan_sim.render import SceneRenderer
from vsplan_sim.rigs import Rig
from vsplan_sim.scene import Scene

__all__ = [
    "FaultySensor",
    "ProjectionSensor",
    "RenderSensor",
    "Sensor",
    "SensorFactory",
    "make_sensor",
    "projection_sensor",
    "render_sensor",
    "sensor_factory",
    "target_detector",
]

Array = NDArray[np.float64]


class Sensor(Protocol):
    name: str
    marker_radius: float  # radius [m] of the markers whose image centres the sensor reports (0: points)

    def measure(self, timings: dict[str, float]) -> Detection: ...


class RenderSensor:
    """Render + OpenCV detection (the default): the detector's frame in the tracker's windows
    only, each drawn alone when they are few and small
    (:meth:`vsplan_sim.render.SceneRenderer.eye_windows`), else drawn whole
    (:meth:`~vsplan_sim.render.SceneRenderer.draw_eye`) and read in the windows; drawn and read whole
    when the windows do not decide."""

    name = "render"

    def __init__(self, scene: Scene, renderer: SceneRenderer, data: mujoco.MjData) -> None:
        self.renderer, self.data = renderer, data
        self.detector = target_detector(scene.apriltag, scene.marker_rgb)
        self.marker_radius = scene.marker_radius
        opencv_one_thread()
        self.size = (scene.camera.width, scene.camera.height)

    def measure(self, timings: dict[str, float]) -> Detection:
        renderer, data = self.renderer, self.data
        drawn = False

        def read(windows: NDArray[np.int64] | None):
            nonlocal drawn
            if windows is not None and not drawn:  # the windows alone, when they are few and small
                got = renderer.eye_windows(data, windows)
                if got is not None:
                    crops, drawing, reading = got
                    timings["render"] += drawing
                    timings["readback"] += reading
                    return crops
            if not drawn:
                begin = time.perf_counter()
                renderer.draw_eye(data)
                timings["render"] += time.perf_counter() - begin
                drawn = True
            begin = time.perf_counter()
            pixels = renderer.read(windows)
            timings["readback"] += time.perf_counter() - begin
            return pixels

        start = time.perf_counter()
        before = timings["render"] + timings["readback"]
        detection = self.detector.detect_from(read, *self.size)
        timings["detect"] += time.perf_counter() - start - (timings["render"] + timings["readback"] - before)
        return detection


def target_detector(tag: AprilTag | None, marker_rgb: NDArray[np.uint8]) -> TagDetector | TrackingDetector:
    """The detector of a target: ``tag``'s, or (``None``) the markers' of colours ``marker_rgb``
    (N, 3), tracked in windows. Both have ``detect(image)`` and ``detect_from(read, W, H)``."""
    if tag is not None:
        return TagDetector(tag)
    return TrackingDetector(MarkerDetector(marker_rgb))


class ProjectionSensor:
    """The analytic projection of the target points at the true camera pose."""

    name = "projection"
    marker_radius = 0.0

    def __init__(self, scene: Scene, rig: Rig) -> None:
        self.scene, self.rig = scene, rig

    def measure(self, timings: dict[str, float]) -> Detection:
        start = time.perf_counter()
        cam, T_wc = self.scene.camera, self.rig.pose()
        X_c = T_wc.inverse().transform(self.scene.points_w)
        missing = tuple(
            border_loss(sphere_image_bounds(cam, X_c, self.scene.marker_radius), cam.width, cam.height)
        )
        tag = self.scene.apriltag
        if tag is not None and any(missing):  # a tag is found whole or not at all
            missing = (f"tag {tag.family} id {tag.id} not found: a corner "
                       f"{next(m for m in missing if m)}",) * len(missing)  # fmt: skip
        found = np.array([m is None for m in missing])
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = cam.uv_from_xy(X_c[:, :2] / X_c[:, 2:])
        timings["detect"] += time.perf_counter() - start
        return Detection(np.where(found[:, None], uv, np.nan), np.zeros(len(uv)), missing)


class FaultySensor:
    """Any sensor with Gaussian noise of ``noise_px`` [px] on every feature, and frames lost with
    probability ``drop_rate``; one seeded random stream for both."""

    def __init__(self, base: Sensor, noise_px: float, drop_rate: float, seed: int) -> None:
        self.base, self.noise_px, self.drop_rate = base, noise_px, drop_rate
        self.rng = np.random.default_rng(seed)
        self.name, self.marker_radius = base.name, base.marker_radius

    def measure(self, timings: dict[str, float]) -> Detection:
        d = self.base.measure(timings)
        noise = self.rng.normal(scale=self.noise_px, size=d.uv.shape) if self.noise_px > 0.0 else 0.0
        if self.drop_rate > 0.0 and self.rng.random() < self.drop_rate:
            n = len(d.uv)
            return Detection(np.full((n, 2), np.nan), np.zeros(n), ("frame lost",) * n)
        return Detection(d.uv + noise, d.area_px, d.missing)


#: What a sensor's factory is given: the scene, its renderer, MuJoCo's data and the rig; a
#: sensor registered under the entry points ``vsplan.sensors`` is such a factory.
SensorFactory = Callable[[Scene, SceneRenderer, mujoco.MjData, Rig], Sensor]


def render_sensor(scene: Scene, renderer: SceneRenderer, data: mujoco.MjData, rig: Rig) -> Sensor:
    """``render``: :class:`RenderSensor`."""
    return RenderSensor(scene, renderer, data)


def projection_sensor(scene: Scene, renderer: SceneRenderer, data: mujoco.MjData, rig: Rig) -> Sensor:
    """``projection``: :class:`ProjectionSensor`."""
    return ProjectionSensor(scene, rig)


@functools.cache
def sensor_factory(kind: str) -> SensorFactory:
    """The factory registered as ``kind`` under the entry points ``vsplan.sensors``."""
    eps = [ep for ep in registered(SENSOR_GROUP) if ep.name == kind]
    if not eps:
        check_choice("--sensor", kind, names_of(SENSOR_GROUP))  # the one-line error, closest name
    where = f"the sensor {kind!r} ({eps[0].value}, entry point of {SENSOR_GROUP})"
    try:
        factory = eps[0].load()
    except Exception as e:  # a broken plug-in: its own error, named
        raise DependencyError(f"{where} failed to load: {type(e).__name__}: {e}") from None
    if not callable(factory):
        raise DependencyError(f"{where} is a {type(factory).__name__}, expected a factory of sensors")
    return factory


def make_sensor(
    kind: str,
    settings: SensorSettings,
    scene: Scene,
    renderer: SceneRenderer,
    data: mujoco.MjData,
    rig: Rig,
) -> Sensor:
    """The sensor registered as ``kind`` (``render``, ``projection`` or a plug-in's, see
    :data:`SensorFactory`) with the faults of ``settings``."""
    base = sensor_factory(kind)(scene, renderer, data, rig)
    if settings.noise_px > 0.0 or settings.drop_rate > 0.0:
        return FaultySensor(base, settings.noise_px, settings.drop_rate, settings.seed)
    return base
