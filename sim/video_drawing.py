"""The frames of an episode's video, drawn in the video worker (:mod:`vsplan_sim.video_worker`).

Left panel, the camera image as the detector saw it (its black background painted grey), with
the margin box, the desired image trajectory of every point (thin, in the point's colour), the
final desired features marked "+" as in the paper's Fig. 7, the detected points (circles), a
legend, the error's definition and a line of text (step, time, feature error, least margin).
Right panel, an outside view of the scene (a sky where nothing is rendered) with the target
drawn as a plate carrying its points, the straight path (grey), the planned path (blue), the
path the camera actually took (green), the camera as a frustum, and a legend.

What a worker receives is defined here too (:class:`VideoInputs`, :class:`VideoFrame`); this
module imports neither the planner nor the episode loop, so that a worker starts fast.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import cv2
import mujoco
import numpy as np
from numpy.typing import NDArray

from vsplan.poses import Pose
from vsplan_sim.render import SceneRenderer, set_render_state
from vsplan_sim.scene import build_scene

if TYPE_CHECKING:
    from vsplan.settings.records import Scenario
    from vsplan_sim.records import EpisodeContext

__all__ = ["FrameDrawer", "VideoFrame", "VideoInputs"]

Image = NDArray[np.uint8]

MARGIN_COLOUR = (255, 150, 0)
TEXT_COLOUR = (20, 20, 20)


def _draw_path(image: Image, uv: NDArray, colour: tuple[int, int, int] | int, thickness: int = 1) -> None:
    ok = np.all(np.isfinite(uv), axis=-1)
    if ok.sum() >= 2:
        pts = np.round(uv[ok] * 16).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(image, [pts], False, colour, thickness, cv2.LINE_AA, shift=4)


class _Overlay:
    """Lines drawn once and laid over every frame with their anti-aliased edges: ``draw(image,
    colour)`` is called on a black colour layer with the shapes' colours and on a coverage mask
    with 255; a frame becomes ``frame (1 - coverage) + layer``. :meth:`add` draws more (the
    camera's trail, a segment per frame)."""

    def __init__(self, height: int, width: int) -> None:
        self.layer = np.zeros((height, width, 3), dtype=np.uint8)
        self.cover = np.zeros((height, width), dtype=np.uint8)
        self._keep: Image | None = None

    def add(self, draw: Callable[[Image, Callable[[tuple[int, int, int]], object]], None]) -> None:
        draw(self.layer, lambda colour: colour)
        draw(self.cover, lambda colour: 255)
        self._keep = None

    def over(self, frame: Image) -> Image:
        if self._keep is None:
            self._keep = cv2.merge([255 - self.cover] * 3)
        return cv2.add(cv2.multiply(frame, self._keep, scale=1.0 / 255.0), self.layer)


#: The eye panel's background (the backdrop's grey as rendered), and the outside view's render scale: drawn
#: at half the size and resized, a quarter of the pixels for the software renderer to fill.
GROUND = (92, 92, 92)
OUTSIDE_SCALE = 0.5

#: The outside view's background where nothing is rendered, the target plate's and the executed
#: path's colours, and the camera frustum's depth as a fraction of the outside camera's distance.
SKY = (206, 214, 226)
PLATE_COLOUR = (226, 212, 170)
TRAIL_COLOUR = (20, 170, 40)
FRUSTUM_SCALE = 0.06
FONT = cv2.FONT_HERSHEY_SIMPLEX


def _legend(image: Image, ink: Callable, x: int, y: int, entries: list[tuple[str, tuple, str]]) -> None:
    """A legend box at ``(x, y)`` (top left): one row per ``(glyph, colour, text)``, glyph one
    of ``line``, ``circle``, ``plus``, ``frustum``, ``plate``."""
    cv2.rectangle(image, (x, y), (x + 160, y + 16 * len(entries) + 4), ink((245, 245, 245)), -1)
    cv2.rectangle(image, (x, y), (x + 160, y + 16 * len(entries) + 4), ink((150, 150, 150)), 1)
    for row, (glyph, colour, text) in enumerate(entries):
        cy, c = y + 12 + 16 * row, ink(colour)
        if glyph == "line":
            cv2.line(image, (x + 6, cy - 3), (x + 26, cy - 3), c, 2, cv2.LINE_AA)
        elif glyph == "circle":
            cv2.circle(image, (x + 16, cy - 3), 6, c, 1, cv2.LINE_AA)
        elif glyph == "plus":
            cv2.drawMarker(image, (x + 16, cy - 3), c, cv2.MARKER_CROSS, 12, 1, cv2.LINE_AA)
        elif glyph == "frustum":
            cv2.polylines(
                image,
                [np.array([[x + 8, cy - 3], [x + 24, cy - 8], [x + 24, cy + 2]])],
                True,
                c,
                1,
                cv2.LINE_AA,
            )
        else:
            cv2.rectangle(image, (x + 8, cy - 8), (x + 24, cy + 2), c, -1)
        cv2.putText(image, text, (x + 32, cy + 1), FONT, 0.38, ink(TEXT_COLOUR), 1, cv2.LINE_AA)


@dataclass(frozen=True, eq=False)
class VideoInputs:
    """What every frame of an episode's video shares: the scenario (the scene is built from it
    again), the controller's name, the desired features (N, 2) [px], the desired image path
    (T, N, 2) [px] and the straight and planned camera paths (K, 3) [m] (``None`` without a plan)."""

    scenario: Scenario
    controller: str
    uv_star: NDArray[np.float64]
    path_uv: NDArray[np.float64] | None
    straight_w: NDArray[np.float64] | None
    planned_w: NDArray[np.float64] | None

    @classmethod
    def from_context(cls, context: EpisodeContext) -> VideoInputs:
        """The inputs of an episode's context (in vsplan's process)."""
        plan, trajectory = context.plan, context.trajectory
        return cls(
            context.scenario, context.controller, np.asarray(context.uv_star),
            trajectory.path_uv() if trajectory else None,
            plan.positions(planned=False) if plan else None, plan.positions(planned=True) if plan else None,
        )  # fmt: skip


@dataclass(frozen=True, eq=False)
class VideoFrame:
    """What one frame is drawn from: the step's time [s], true camera pose and measured features
    (N, 2) [px] (NaN: not measured), the state the images depend on
    (:func:`vsplan_sim.render.render_state`) and the camera's positions (K, 3) [m] since the previous
    frame's (that one included)."""

    t: float
    T_wc: Pose
    uv_detected: NDArray[np.float64]
    state: NDArray[np.float64]
    trail: NDArray[np.float64]


class FrameDrawer:
    """The worker's side: the scene built from ``inputs.scenario``, its own ``MjData`` and
    renderer, and the drawing. What does not change from frame to frame (the margin box, the
    desired image paths and final features, the straight and planned paths in the outside view)
    is drawn once; the trail grows by a segment per frame. Close it when done."""

    def __init__(self, inputs: VideoInputs) -> None:
        self.inputs = inputs
        self.scene = build_scene(inputs.scenario)
        self._data = mujoco.MjData(self.scene.model)
        self._renderer = SceneRenderer(self.scene)
        self._grounds: dict[tuple, Image] = {}
        self._eye, self._outside = self._eye_overlay(inputs), self._outside_overlay(inputs)

    def draw(self, frame: VideoFrame) -> Image:
        """The frame (H, 2 W, 3): the eye panel beside the outside view."""
        set_render_state(self.scene.model, self._data, frame.state)
        eye = self._eye_panel(frame, self._on_ground(self._renderer.eye_frame(self._data)))
        outside = self._outside_panel(frame, self._renderer.outside(self._data, OUTSIDE_SCALE))
        return np.hstack([eye, outside])

    def close(self) -> None:
        self._renderer.close()

    def _on_ground(self, image: Image, colour: tuple[int, int, int] = GROUND) -> Image:
        """``image`` with its black background (nothing rendered there) painted ``colour``, in
        place (:data:`GROUND`: the detector's frame leaves out the scenery, whose rendering
        doubled the time per frame; the markers' pixels are as detected). Background means grey
        level 0 (OpenCV's ``RGB2GRAY`` rounds to 0: only pixels within a few levels of black, in
        blue up to 4), one pass 3.5 x faster than an exact three-channel test."""
        key = (image.shape, colour)
        if key not in self._grounds:
            self._grounds[key] = np.empty_like(image)
            self._grounds[key][:] = colour
        black = cv2.compare(cv2.cvtColor(image, cv2.COLOR_RGB2GRAY), 0, cv2.CMP_EQ)
        return cv2.copyTo(self._grounds[key], black, image)

    def _eye_overlay(self, inputs: VideoInputs) -> _Overlay:
        s = inputs.scenario
        w, h = s.camera.width, s.camera.height
        m_u, m_v = s.constraints.margin_u_px, s.constraints.margin_v_px
        desired = inputs.path_uv
        colours = [tuple(int(c) for c in rgb) for rgb in self.scene.marker_rgb]
        overlay = _Overlay(h, w)

        def draw(image: Image, ink: Callable) -> None:
            cv2.rectangle(
                image, (round(m_u), round(m_v)), (round(w - m_u), round(h - m_v)), ink(MARGIN_COLOUR), 1
            )
            for k, colour in enumerate(colours):
                if desired is not None:
                    _draw_path(image, desired[:, k], ink(tuple(int(0.6 * c) for c in colour)))
                u, v = inputs.uv_star[k]
                cv2.drawMarker(
                    image, (round(u), round(v)), ink((0, 0, 0)), cv2.MARKER_CROSS, 14, 1, cv2.LINE_AA
                )
            entries = [("circle", (0, 0, 0), "detected feature")]
            if desired is not None:
                entries.append(("line", tuple(int(0.6 * c) for c in colours[0]), "desired path s*(t)"))
            entries += [("plus", (0, 0, 0), "desired image"), ("line", MARGIN_COLOUR, f"margin {m_u:g} px")]
            _legend(image, ink, w - 168, 8, entries)
            definition = "error: max over points |s - s*| to the desired image"
            cv2.putText(image, definition, (6, h - 24), FONT, 0.4, ink(TEXT_COLOUR), 1, cv2.LINE_AA)

        overlay.add(draw)
        return overlay

    def _outside_overlay(self, inputs: VideoInputs) -> _Overlay:
        cam, T = self.scene.outside_camera, self.scene.outside_T_wc
        overlay = _Overlay(cam.height, cam.width)
        uv_target, _ = cam.project(self.scene.points_w, T)
        plate = cv2.convexHull(np.round(uv_target * 16).astype(np.int32))
        paths = []
        if inputs.straight_w is not None:
            paths = [
                (cam.project(inputs.straight_w, T)[0], (120, 120, 120), 1),
                (cam.project(inputs.planned_w, T)[0], (30, 80, 230), 2),
            ]

        def draw(image: Image, ink: Callable) -> None:
            cv2.fillPoly(image, [plate], ink(PLATE_COLOUR), cv2.LINE_AA, shift=4)  # the target as a plate
            cv2.polylines(image, [plate], True, ink((60, 60, 60)), 1, cv2.LINE_AA, shift=4)
            for uv, colour, thickness in paths:
                _draw_path(image, uv, ink(colour), thickness)
            entries = [("line", (120, 120, 120), "straight path"), ("line", (30, 80, 230), "planned path")]
            entries += [("line", TRAIL_COLOUR, "executed path"), ("frustum", TRAIL_COLOUR, "camera")]
            entries += [("plate", PLATE_COLOUR, "target and its points")]
            _legend(image, ink, 8, cam.height - 8 - 16 * len(entries), entries)

        overlay.add(draw)
        return overlay

    def _eye_panel(self, record: VideoFrame, image: Image) -> Image:
        frame = self._eye.over(image)
        s, uv_star = self.inputs.scenario, self.inputs.uv_star
        h = s.camera.height
        for k in range(len(uv_star)):
            if np.all(np.isfinite(record.uv_detected[k])):
                u, v = record.uv_detected[k]
                cv2.circle(frame, (round(16 * u), round(16 * v)), 16 * 7, (0, 0, 0), 1, cv2.LINE_AA, shift=4)
        error = np.linalg.norm(record.uv_detected - uv_star, axis=1)
        with np.errstate(invalid="ignore"):
            margin = (
                np.nanmin(s.camera.margin(record.uv_detected))
                if np.isfinite(record.uv_detected).any()
                else np.nan
            )
        worst = np.nanmax(error) if np.isfinite(error).any() else np.nan
        step = round(record.t / s.servo.dt)
        text = f"step {step}  t {record.t:5.2f} s  error {worst:6.2f} px  margin {margin:5.1f} px"
        cv2.putText(frame, text, (6, h - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.42, TEXT_COLOUR, 1, cv2.LINE_AA)
        cv2.putText(
            frame,
            self.inputs.controller,
            (6, 16),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.5,
            TEXT_COLOUR,
            1,
            cv2.LINE_AA,
        )
        return frame

    def _outside_panel(self, frame: VideoFrame, drawn: Image) -> Image:
        """The outside view, ``drawn`` at :data:`OUTSIDE_SCALE` (fewer pixels to render)."""
        cam, T = self.scene.outside_camera, self.scene.outside_T_wc
        record = frame
        if len(frame.trail) >= 2:
            uv_new = cam.project(frame.trail, T)[0]
            self._outside.add(lambda image, ink: _draw_path(image, uv_new, ink(TRAIL_COLOUR), 2))
        drawn = self._on_ground(drawn, SKY)
        frame = self._outside.over(cv2.resize(drawn, (cam.width, cam.height), interpolation=cv2.INTER_LINEAR))
        uv_target, _ = cam.project(self.scene.points_w, T)
        for (u, v), rgb in zip(uv_target, self.scene.marker_rgb, strict=True):
            cv2.circle(frame, (round(u), round(v)), 3, tuple(int(c) for c in rgb), -1, cv2.LINE_AA)
        depth = FRUSTUM_SCALE * float(np.linalg.norm(T.t - self.scene.points_w.mean(axis=0)))
        corners, _ = cam.project(self.scene.camera.frustum(record.T_wc, depth), T)
        centre, _ = cam.project(record.T_wc.t[None], T)
        if np.isfinite(corners).all() and np.isfinite(centre).all():
            pts = np.round(np.vstack([centre, corners]) * 16).astype(np.int32)
            for k in range(1, 5):
                cv2.line(frame, tuple(pts[0]), tuple(pts[k]), TRAIL_COLOUR, 1, cv2.LINE_AA, shift=4)
            cv2.polylines(frame, [pts[1:]], True, TRAIL_COLOUR, 2, cv2.LINE_AA, shift=4)
        cv2.putText(
            frame, "outside view", (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.5, TEXT_COLOUR, 1, cv2.LINE_AA
        )
        return frame
