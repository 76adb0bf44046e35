"""Frames to an H.264 MP4 file through the ffmpeg that imageio's plugin ships, atomically."""

from __future__ import annotations

import contextlib
import subprocess
import tempfile
from fractions import Fraction
from pathlib import Path
from typing import BinaryIO

import cv2
import imageio_ffmpeg
import numpy as np
from numpy.typing import NDArray

from vsplan.errors import OutputError
from vsplan.io import check_suffix, commit, deferred_interrupts, temporary_path

__all__ = ["VideoWriter", "last_line"]

Image = NDArray[np.uint8]

#: x264 constant rate factor: 0 lossless .. 51 worst; 15 keeps one-pixel lines crisp.
CRF = 15
#: x264's speed preset and threads: encoding runs beside the loop, on the other core of a 2-core
#: machine. Measured with a frame every 4th step (``paper``, two runs each): 4.3 ms per step with
#: these, 4.5 ms with x264's default (``medium``, a thread per core), within the runs' spread;
#: ``ultrafast`` takes the least CPU from the loop and benchmark workers, for files about 3 x
#: larger than ``veryfast``'s (0.8 MB for ``paper``).
PRESET = "ultrafast"
ENCODER_THREADS = 1


#: A video file's suffix, and what it is written as.
VIDEO_SUFFIXES, VIDEO_FORMAT = (".mp4",), "the video is H.264 in MP4"


class VideoWriter:
    """Frames (H, W, 3) uint8 RGB to an H.264 MP4 file, atomically (``close`` renames it into place).

    Frames are piped to the ffmpeg that imageio's plugin ships (``imageio_ffmpeg``) as planar
    YUV 4:2:0, converted here (OpenCV's ``COLOR_RGB2YUV_I420``: BT.601, limited range, what
    ffmpeg's own conversion gives). Measured on this project's machine, 1024 x 512 frames:
    ffmpeg's CPU time per frame 3.9 ms from RGB, 1.9 ms from YUV, for a conversion of 0.16 ms
    here; the video is as close to the frames (mean absolute error 0.94 against 0.98 levels).

    ffmpeg runs in its own session, so a Ctrl-C on the terminal reaches only vsplan, and its
    messages go to a temporary file: a failed encode is an :class:`~vsplan.errors.OutputError`
    carrying ffmpeg's last message, and a discarded video (``close(keep=False)``, e.g. on an
    interrupt, possibly in the middle of a frame) kills ffmpeg at once and prints nothing.
    """

    def __init__(self, path: str | Path, fps: float) -> None:
        self.path = check_suffix(path, "video", VIDEO_SUFFIXES, VIDEO_FORMAT)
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
            "-f", "rawvideo", "-pix_fmt", "yuv420p", "-s", f"{width}x{height}",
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
        """Write ``frame`` (H, W, 3) uint8 RGB, the size of the first frame (odd sizes are padded
        by one row or column)."""
        h, w = frame.shape[:2]
        if h % 2 or w % 2:  # yuv420p needs even sizes
            frame = np.pad(frame, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")
        size = (frame.shape[1], frame.shape[0])
        if self._closed:  # a closed writer never starts another encoder (and file)
            raise OutputError(str(self.path), "a frame was written after the video was closed")
        if self._process is None:
            self._start(*size)
        elif size != self._size:
            raise ValueError(f"video frame of {size[0]}x{size[1]} px after frames of {self._size}")
        yuv = cv2.cvtColor(np.ascontiguousarray(frame, dtype=np.uint8), cv2.COLOR_RGB2YUV_I420)
        try:
            self._process.stdin.write(memoryview(yuv).cast("B"))
        except BrokenPipeError:
            self._fail("ffmpeg stopped")
        self.frames += 1

    def close(self, *, keep: bool = True) -> None:
        """Finish the file and rename it to ``path`` (or discard it if not ``keep``); once. The
        whole of it with interrupts held: one between marking it closed and the clean-up would
        leave ffmpeg and its file (seen in the video worker, which is stopped by SIGTERM)."""
        with deferred_interrupts():
            if self._closed:
                return
            self._closed = True
            process, self._process = self._process, None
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
        raise OutputError(str(self.path), f"{what}: {last_line(self._log) or 'no message'}")


def last_line(log: BinaryIO) -> str:
    """The last line a process wrote to the file ``log`` (its stderr), or ``""``."""
    log.seek(0)
    lines = log.read().decode(errors="replace").strip().splitlines()
    return lines[-1] if lines else ""
