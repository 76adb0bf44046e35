"""Episode videos: MP4 through imageio's ffmpeg plugin, one frame per control step.

Left panel, the camera image as the controller saw it, with the margin box, the desired image
trajectory of every point (thin, in the point's colour), the final desired features marked "+"
as in the paper's Fig. 7, the detected points (circles) and a line of text (step, time,
feature error, least margin). Right panel, an outside view of the scene with the straight path
(grey), the planned path (blue) and the path the camera actually took (green).

The file is written under a temporary name in the same directory and renamed when complete
(:class:`VideoWriter`).
"""

from __future__ import annotations

import contextlib
import subprocess
import tempfile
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
            "-vcodec", "libx264", "-pix_fmt", "yuv420p", "-crf", str(CRF), str(self._tmp),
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
            self._process.stdin.write(np.ascontiguousarray(frame, dtype=np.uint8).tobytes())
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


def _draw_path(image: Image, uv: NDArray, colour: tuple[int, int, int], thickness: int = 1) -> None:
    ok = np.all(np.isfinite(uv), axis=-1)
    if ok.sum() >= 2:
        pts = np.round(uv[ok] * 16).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(image, [pts], False, colour, thickness, cv2.LINE_AA, shift=4)


class EpisodeVideo:
    """An ``on_step`` callback for :func:`sim.episode.run_episode` that writes the video."""

    def __init__(self, path: str | Path, fps: float) -> None:
        self.writer = VideoWriter(path, fps)
        self._desired_paths: NDArray | None = None
        self._trail: list[NDArray] = []

    def __call__(self, record: StepRecord, image: Image | None, context: EpisodeContext) -> None:
        if image is None:  # the projection sensor renders nothing: render the view for the video
            image = context.render_eye()
        if self._desired_paths is None:
            self._desired_paths = context.trajectory.path_uv() if context.trajectory else np.zeros((0, 0, 2))
        eye = self._eye_panel(record, image, context)
        outside = self._outside_panel(record, context)
        self.writer.append(np.hstack([eye, outside]))

    def close(self, *, keep: bool = True) -> None:
        self.writer.close(keep=keep)

    def _eye_panel(self, record: StepRecord, image: Image, context: EpisodeContext) -> Image:
        frame = np.ascontiguousarray(image.copy())
        s = context.scenario
        m_u, m_v = s.constraints.margin_u_px, s.constraints.margin_v_px
        w, h = s.camera.width, s.camera.height
        cv2.rectangle(frame, (round(m_u), round(m_v)), (round(w - m_u), round(h - m_v)), MARGIN_COLOUR, 1)
        colours = [tuple(int(c) for c in rgb) for rgb in context.scene.marker_rgb]
        for k, colour in enumerate(colours):
            if self._desired_paths.size:
                _draw_path(frame, self._desired_paths[:, k], tuple(int(0.6 * c) for c in colour))
            u, v = context.uv_star[k]
            cv2.drawMarker(frame, (round(u), round(v)), (0, 0, 0), cv2.MARKER_CROSS, 14, 1, cv2.LINE_AA)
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
        step = self.writer.frames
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
        frame = np.ascontiguousarray(context.render_outside().copy())
        cam, T = context.scene.outside_camera, context.scene.outside_T_wc
        self._trail.append(record.T_wc.t.copy())
        if context.plan is not None:
            _draw_path(frame, cam.project(context.plan.positions(planned=False), T)[0], (120, 120, 120))
            _draw_path(frame, cam.project(context.plan.positions(planned=True), T)[0], (30, 80, 230), 2)
        _draw_path(frame, cam.project(np.array(self._trail), T)[0], (20, 170, 40), 2)
        uv_target, _ = cam.project(context.scene.points_w, T)
        for (u, v), rgb in zip(uv_target, context.scene.marker_rgb, strict=True):
            cv2.circle(frame, (round(u), round(v)), 3, tuple(int(c) for c in rgb), -1, cv2.LINE_AA)
        uv_camera, _ = cam.project(record.T_wc.t[None], T)
        u, v = uv_camera[0]
        if np.isfinite(uv_camera).all():
            cv2.circle(frame, (round(u), round(v)), 6, (20, 170, 40), 2, cv2.LINE_AA)
        cv2.putText(
            frame, "outside view", (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (240, 240, 240), 1, cv2.LINE_AA
        )
        return frame
