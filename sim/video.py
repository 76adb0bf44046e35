"""Episode videos: MP4, in real time (:data:`VIDEO_FPS`), drawn and encoded by a worker process.

:class:`EpisodeVideo` is the ``on_step`` callback; the frames are drawn by
:mod:`vsplan_sim.video_drawing` (what they show is described there) in :mod:`vsplan_sim.video_worker`, and
written by :class:`~vsplan_sim.video_writer.VideoWriter` under a temporary name in the same directory,
renamed when complete.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import queue
import subprocess
import sys
import tempfile
import threading
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from vsplan.errors import OutputError
from vsplan.io import check_suffix, commit, deferred_interrupts, temporary_path
from vsplan_sim.video_drawing import VideoFrame, VideoInputs
from vsplan_sim.video_writer import VIDEO_FORMAT, VIDEO_SUFFIXES, VideoWriter, last_line

if TYPE_CHECKING:
    from vsplan_sim.records import EpisodeContext, StepRecord

__all__ = ["VIDEO_FPS", "EpisodeVideo", "VideoWriter"]

#: The video's frame rate [1/s]: a frame every ``round(1 / (VIDEO_FPS dt))`` control steps (and
#: the last step's), so that it plays in real time; the camera's trail has every step.
VIDEO_FPS = 25.0


class EpisodeVideo:
    """An ``on_step`` callback for :func:`vsplan_sim.episode.run_episode` that writes the video: a frame
    every :attr:`stride` steps of ``dt`` [s] (``fps`` frames per second of episode time, real time;
    every step when ``dt`` is longer than a frame).

    The frames are rendered, drawn and encoded by a process of their own (``python -m
    vsplan_sim.video_worker``, started here so that its start overlaps the episode's setup): the loop
    only copies the state the images depend on and the step (:class:`VideoFrame`, pickled to
    the worker's stdin by a thread) and goes on. The worker builds the same scene from the
    scenario, sets the state and renders (the same model and state give the same pixels in any
    context, tested), so the eye panel is the detector's frame drawn whole (the windows the
    sensor draws alone are within one grey level of it). It runs on the CPUs but the loop's.
    Measured on ``paper`` (``scripts/bench_loop.py --video``): drawn in the loop, a frame took
    6.6 ms; a thread of this process, sharing the loop's GIL and Mesa's locks, slowed the loop's
    own parts by 45 %; the worker, by the contention of the other core (a busy process there
    slowed them by 39 %).

    The worker runs in its own session (a Ctrl-C on the terminal reaches only vsplan) and writes
    the file atomically (:class:`VideoWriter`): ``close()`` waits for it and raises an
    :class:`~vsplan.errors.OutputError` with its message if it failed (so does the next call once
    it stopped); ``close(keep=False)`` stops it (SIGTERM), and it removes its files; so it does
    when vsplan dies (its stdin ends without the end mark).
    """

    def __init__(self, path: str | Path, dt: float, fps: float = VIDEO_FPS) -> None:
        self.stride = max(1, round(1.0 / (fps * dt)))
        self.path = check_suffix(path, "video", VIDEO_SUFFIXES, VIDEO_FORMAT)  # before the worker starts
        self.fps = 1.0 / (self.stride * dt)
        self._trail: list[NDArray] = []  # the camera's positions, every step
        self._sent = 0  # the trail's positions sent with frames so far
        self.frames = 0
        self._worker = _Worker(self.path)

    def __call__(self, record: StepRecord, context: EpisodeContext, last: bool = False) -> None:
        self._trail.append(record.T_wc.t.copy())
        if (len(self._trail) - 1) % self.stride and not last:
            return
        if self.frames == 0:
            self._worker.start(self.fps, VideoInputs.from_context(context))
        trail = np.array(self._trail[max(self._sent - 1, 0) :])
        self._sent = len(self._trail)
        self._worker.send(VideoFrame(record.t, record.T_wc, record.uv_detected, context.state(), trail))
        self.frames += 1

    def close(self, *, keep: bool = True) -> None:
        """Wait for the worker to finish the file and rename it to ``path`` (or stop the worker
        and remove the file if not ``keep``); once. Interrupted while waiting, the video is
        discarded and the interrupt goes on."""
        if keep and self.frames == 0:
            self._worker.close(keep=False)
            raise OutputError(str(self.path), "no frame was written")
        self._worker.close(keep=keep)


class _Worker:
    """vsplan's end of ``python -m vsplan_sim.video_worker``: messages pickled to its stdin by a feeder
    thread (the loop never waits for the pipe), its messages to a temporary file. The worker
    writes the finished video to a temporary file made here, renamed to ``path`` here (so that
    an interrupt at any moment leaves either no file or the whole video)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._tmp: Path | None = None  # made by start()
        self._log = tempfile.TemporaryFile()  # noqa: SIM115  (closed by close())
        root = str(Path(__file__).resolve().parents[1])  # this vsplan, whatever the caller's path
        env = {
            **os.environ,
            "PYTHONPATH": os.pathsep.join(filter(None, [root, os.environ.get("PYTHONPATH")])),
        }
        with deferred_interrupts():
            try:
                self._process = subprocess.Popen(
                    [sys.executable, "-m", "vsplan_sim.video_worker"], stdin=subprocess.PIPE,
                    stdout=subprocess.DEVNULL, stderr=self._log, env=env, start_new_session=True,
                )  # fmt: skip
            except OSError as e:
                self._log.close()
                reason = f"the video worker could not start ({e.strerror or e})"
                raise OutputError(str(path), reason) from None
        # SimpleQueue: its put is one C call, which an interrupt cannot leave half done (a
        # Queue's Python-level lock could stay held and hang the clean-up)
        self._queue: queue.SimpleQueue[bytes | None] = queue.SimpleQueue()
        self._broken = False  # the pipe broke: the worker stopped
        self._closed = False
        self._feeder = threading.Thread(target=self._feed, name="video-feeder", daemon=True)
        self._feeder.start()

    def start(self, fps: float, inputs: VideoInputs) -> None:
        """The first message: where to write, the frame rate [1/s] and the frames' inputs."""
        with deferred_interrupts():
            self._tmp = temporary_path(self.path, ".tmp.mp4")
        self.send((str(self._tmp), fps, inputs))

    def send(self, message: object) -> None:
        if self._broken:
            reason = self._reason("the video worker stopped")
            self.close(keep=False)
            raise OutputError(str(self.path), reason)
        self._queue.put(pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL))

    def _feed(self) -> None:
        stdin = self._process.stdin
        while (data := self._queue.get()) is not None:
            if not self._broken:
                try:
                    stdin.write(data)
                    stdin.flush()
                except OSError:
                    self._broken = True
        with contextlib.suppress(OSError):
            stdin.close()

    def close(self, *, keep: bool) -> None:
        if self._closed:
            return
        try:  # the clean-up below runs however this ends
            self._closed = True
            if keep:
                self._queue.put(pickle.dumps(None))  # the end mark: finish the file
                self._queue.put(None)
                code = self._process.wait()  # interruptible: then discarded below
                with deferred_interrupts():
                    if code != 0:
                        reason = self._reason(f"the video worker exited with code {code}")
                        raise OutputError(str(self.path), reason)
                    commit(self._tmp, self.path)
        finally:
            with deferred_interrupts():
                if self._process.poll() is None:
                    self._process.terminate()  # the worker removes its own files
                self._queue.put(None)
                self._feeder.join()
                self._process.wait()
                if self._tmp is not None:
                    self._tmp.unlink(missing_ok=True)
                    for left in self._tmp.parent.glob(f".{self._tmp.name}.*"):  # the worker's own, if
                        left.unlink(missing_ok=True)  # it ended without removing them
                self._log.close()

    def _reason(self, what: str) -> str:
        """The worker's last message, or ``what``."""
        return last_line(self._log) or what
