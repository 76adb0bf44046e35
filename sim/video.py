"""Episode videos: MP4 through imageio's ffmpeg plugin, in real time (:data:`VIDEO_FPS`).

Left panel, the camera image as the detector saw it (its black background painted grey), with
the margin box, the desired image trajectory of every point (thin, in the point's colour), the
final desired features marked "+" as in the paper's Fig. 7, the detected points (circles), a
legend, the error's definition and a line of text (step, time, feature error, least margin).
Right panel, an outside view of the scene (a sky where nothing is rendered) with the target
drawn as a plate carrying its points, the straight path (grey), the planned path (blue), the
path the camera actually took (green), the camera as a frustum, and a legend.

The file is written under a temporary name in the same directory and renamed when complete
(:class:`VideoWriter`).
"""

from __future__ import annotations

import contextlib
import subprocess
import tempfile
from collections.abc import Callable
from fractions import Fraction
from pathlib import Path

import cv2
import imageio_ffmpeg
import numpy as np
from numpy.typing import NDArray

from sim.episode import EpisodeContext, StepRecord
from vsplan.errors import OutputError
from vsplan.io import commit, deferred_interrupts, temporary_path

__all__ = ["EpisodeVideo", "VideoWriter"]

Image = NDArray[np.uint8]

MARGIN_COLOUR = (255, 150, 0)
TEXT_COLOUR = (20, 20, 20)
#: x264 constant rate factor: 0 lossless .. 51 worst; 15 keeps one-pixel lines crisp.
CRF = 15
#: x264's speed preset and threads: encoding runs beside the loop, on the other core of a 2-core
#: machine. Measured with a frame every 4th step (``paper``, two runs each): 4.3 ms per step with
#: these, 4.5 ms with x264's default (``medium``, a thread per core), within the runs' spread;
#: ``ultrafast`` takes the least CPU from the loop and benchmark workers, for files about 3 x
#: larger than ``veryfast``'s (0.8 MB for ``paper``).
PRESET = "ultrafast"
ENCODER_THREADS = 1


class VideoWriter:
    """Frames (H, W, 3) uint8 RGB to an H.264 MP4 file, atomically (``close`` renames it into place).

    Frames are piped to the ffmpeg that imageio's plugin ships (``imageio_ffmpeg``). ffmpeg runs
    in its own session, so a Ctrl-C on the terminal reaches only vsplan, and its messages go to a
    temporary file: a failed encode is an :class:`~vsplan.errors.OutputError` carrying ffmpeg's
    last message, and a discarded video (``close(keep=False)``, e.g. on an interrupt, possibly in
    the middle of a frame) kills ffmpeg at once and prints nothing.
    """

    def __init__(self, path: str | Path, fps: float) -> None:
        self.path = Path(path)
        self.fps = fps
        self._tmp: Path | None = None  # created with the first frame
        self._log = tempfile.TemporaryFile()  # noqa: SIM115  (closed by close())
        self._process: subprocess.Popen | None = None
        self._size: tuple[int, int] | None = None
        self._closed = False
        self.frames = 0

    def _start(self, width: int, height: int) -> None:
        """Create the temporary file and start ffmpeg; an interrupt waits until both are known."""
        with deferred_interrupts():
            self._tmp = temporary_path(self.path, ".tmp.mp4")  # ffmpeg picks the format by suffix
            self._size, self._process = (width, height), self._popen(width, height)

    def _popen(self, width: int, height: int) -> subprocess.Popen:
        command = [
            imageio_ffmpeg.get_ffmpeg_exe(), "-y", "-v", "error",
            "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{width}x{height}",
            "-r", str(Fraction(self.fps).limit_denominator()), "-i", "-", "-an",
            "-vcodec", "libx264", "-pix_fmt", "yuv420p", "-crf", str(CRF), "-preset", PRESET,
            "-threads", str(ENCODER_THREADS), str(self._tmp),
        ]  # fmt: skip
        try:
            return subprocess.Popen(
                command, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=self._log,
                start_new_session=True,
            )  # fmt: skip
        except OSError as e:
            raise OutputError(str(self.path), f"ffmpeg could not start ({e.strerror or e})") from None

    def append(self, frame: Image) -> None:
        h, w = frame.shape[:2]
        if h % 2 or w % 2:  # yuv420p needs even sizes
            frame = np.pad(frame, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")
        size = (frame.shape[1], frame.shape[0])
        if self._process is None:
            self._start(*size)
        elif size != self._size:
            raise ValueError(f"video frame of {size[0]}x{size[1]} px after frames of {self._size}")
        try:
            self._process.stdin.write(memoryview(np.ascontiguousarray(frame, dtype=np.uint8)).cast("B"))
        except BrokenPipeError:
            self._fail("ffmpeg stopped")
        self.frames += 1

    def close(self, *, keep: bool = True) -> None:
        """Finish the file and rename it to ``path`` (or discard it if not ``keep``); once."""
        if self._closed:
            return
        self._closed = True
        process, self._process = self._process, None
        with deferred_interrupts():
            try:
                if not keep:
                    if process is not None:
                        process.kill()
                        process.wait()
                    return
                if process is None:
                    raise OutputError(str(self.path), "no frame was written")
                with contextlib.suppress(BrokenPipeError):
                    process.stdin.close()
                if process.wait() != 0:
                    self._fail(f"ffmpeg exited with code {process.returncode}")
                commit(self._tmp, self.path)
            finally:
                if self._tmp is not None:
                    self._tmp.unlink(missing_ok=True)
                self._log.close()

    def _fail(self, what: str) -> None:
        self._log.seek(0)
        lines = self._log.read().decode(errors="replace").strip().splitlines()
        raise OutputError(str(self.path), f"{what}: {lines[-1] if lines else 'no message'}")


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


#: The video's frame rate [1/s]: a frame every ``round(1 / (VIDEO_FPS dt))`` control steps (and
#: the last step's), so that it plays in real time; the camera's trail has every step.
VIDEO_FPS = 25.0


class EpisodeVideo:
    """An ``on_step`` callback for :func:`sim.episode.run_episode` that writes the video: a frame
    every :attr:`stride` steps of ``dt`` [s] (``fps`` frames per second of episode time, real time;
    every step when ``dt`` is longer than a frame). What does not change from frame to frame
    (the margin box, the desired image paths and final features, the straight and planned paths
    in the outside view) is drawn once; the trail grows by a segment per frame."""

    def __init__(self, path: str | Path, dt: float, fps: float = VIDEO_FPS) -> None:
        self.stride = max(1, round(1.0 / (fps * dt)))
        self.dt = dt
        self.writer = VideoWriter(path, fps=1.0 / (self.stride * dt))
        self._steps = 0
        self._trail: list[NDArray] = []  # the camera's positions, every step
        self._drawn = 0  # the trail's positions drawn so far
        self._eye: _Overlay | None = None
        self._outside: _Overlay | None = None
        self._grounds: dict[tuple, Image] = {}

    def __call__(self, record: StepRecord, context: EpisodeContext, last: bool = False) -> None:
        self._trail.append(record.T_wc.t.copy())
        self._steps += 1
        if (self._steps - 1) % self.stride and not last:
            return
        if self._eye is None:
            self._eye, self._outside = self._eye_overlay(context), self._outside_overlay(context)
        eye = self._eye_panel(record, self._on_ground(context.render_eye()), context)
        outside = self._outside_panel(record, context)
        self.writer.append(np.hstack([eye, outside]))

    def close(self, *, keep: bool = True) -> None:
        self.writer.close(keep=keep)

    def _on_ground(self, image: Image, colour: tuple[int, int, int] = GROUND) -> Image:
        """``image`` with its black background (nothing rendered there) painted ``colour``
        (:data:`GROUND`: the detector's frame leaves out the scenery, whose rendering doubled
        the time per frame; the markers' pixels are as detected)."""
        key = (image.shape, colour)
        if key not in self._grounds:
            self._grounds[key] = np.empty_like(image)
            self._grounds[key][:] = colour
        black = cv2.inRange(image, (0, 0, 0), (0, 0, 0))
        return cv2.copyTo(self._grounds[key], black, image)

    @staticmethod
    def _eye_overlay(context: EpisodeContext) -> _Overlay:
        s = context.scenario
        w, h = s.camera.width, s.camera.height
        m_u, m_v = s.constraints.margin_u_px, s.constraints.margin_v_px
        desired = context.trajectory.path_uv() if context.trajectory else None
        colours = [tuple(int(c) for c in rgb) for rgb in context.scene.marker_rgb]
        overlay = _Overlay(h, w)

        def draw(image: Image, ink: Callable) -> None:
            cv2.rectangle(
                image, (round(m_u), round(m_v)), (round(w - m_u), round(h - m_v)), ink(MARGIN_COLOUR), 1
            )
            for k, colour in enumerate(colours):
                if desired is not None:
                    _draw_path(image, desired[:, k], ink(tuple(int(0.6 * c) for c in colour)))
                u, v = context.uv_star[k]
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

    @staticmethod
    def _outside_overlay(context: EpisodeContext) -> _Overlay:
        cam, T = context.scene.outside_camera, context.scene.outside_T_wc
        overlay = _Overlay(cam.height, cam.width)
        uv_target, _ = cam.project(context.scene.points_w, T)
        plate = cv2.convexHull(np.round(uv_target * 16).astype(np.int32))
        paths = []
        if context.plan is not None:
            paths = [
                (cam.project(context.plan.positions(planned=False), T)[0], (120, 120, 120), 1),
                (cam.project(context.plan.positions(planned=True), T)[0], (30, 80, 230), 2),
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

    def _eye_panel(self, record: StepRecord, image: Image, context: EpisodeContext) -> Image:
        frame = self._eye.over(image)
        s = context.scenario
        h = s.camera.height
        for k in range(len(context.uv_star)):
            if np.all(np.isfinite(record.uv_detected[k])):
                u, v = record.uv_detected[k]
                cv2.circle(frame, (round(16 * u), round(16 * v)), 16 * 7, (0, 0, 0), 1, cv2.LINE_AA, shift=4)
        error = np.linalg.norm(record.uv_detected - context.uv_star, axis=1)
        with np.errstate(invalid="ignore"):
            margin = (
                np.nanmin(s.camera.margin(record.uv_detected))
                if np.isfinite(record.uv_detected).any()
                else np.nan
            )
        worst = np.nanmax(error) if np.isfinite(error).any() else np.nan
        step = round(record.t / self.dt)
        text = f"step {step}  t {record.t:5.2f} s  error {worst:6.2f} px  margin {margin:5.1f} px"
        cv2.putText(frame, text, (6, h - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.42, TEXT_COLOUR, 1, cv2.LINE_AA)
        cv2.putText(
            frame,
            f"{context.controller}",
            (6, 16),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.5,
            TEXT_COLOUR,
            1,
            cv2.LINE_AA,
        )
        return frame

    def _outside_panel(self, record: StepRecord, context: EpisodeContext) -> Image:
        cam, T = context.scene.outside_camera, context.scene.outside_T_wc
        new = np.array(self._trail[max(self._drawn - 1, 0) :])  # from the last point drawn on
        if len(new) >= 2:
            uv_new = cam.project(new, T)[0]
            self._outside.add(lambda image, ink: _draw_path(image, uv_new, ink(TRAIL_COLOUR), 2))
        self._drawn = len(self._trail)
        frame = self._outside.over(self._on_ground(context.render_outside(OUTSIDE_SCALE), SKY))
        uv_target, _ = cam.project(context.scene.points_w, T)
        for (u, v), rgb in zip(uv_target, context.scene.marker_rgb, strict=True):
            cv2.circle(frame, (round(u), round(v)), 3, tuple(int(c) for c in rgb), -1, cv2.LINE_AA)
        depth = FRUSTUM_SCALE * float(np.linalg.norm(T.t - context.scene.points_w.mean(axis=0)))
        corners, _ = cam.project(context.scene.camera.frustum(record.T_wc, depth), T)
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
