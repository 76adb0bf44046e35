"""Progress on a terminal: one status line on stderr, rewritten in place.

:class:`StatusLine` writes ``\\r`` + text + "erase to the end of the line", at most every
``interval_s``; :meth:`StatusLine.clear` removes it, so that what follows (a summary, or
``vsplan: interrupted``) starts on a clean line. :class:`EpisodeProgress` is the ``on_step``
callback of :func:`vsplan_sim.episode.run_episode` that shows the step, the simulated time, the
feature error and the least margin of an episode; :class:`BenchProgress` counts the episodes of
a benchmark with the time left (on a terminal in place, elsewhere one line every tenth).
"""

from __future__ import annotations

import math
import sys
import time
from typing import TextIO

import numpy as np

from vsplan_sim.records import EpisodeContext, StepRecord

__all__ = ["BenchProgress", "EpisodeProgress", "StatusLine", "expected_steps"]

ERASE_LINE = "\x1b[K"


class StatusLine:
    """One line on ``stream`` (a terminal), rewritten in place at most every ``interval_s``."""

    def __init__(self, stream: TextIO | None = None, interval_s: float = 0.1) -> None:
        self.stream = stream or sys.stderr
        self.interval_s = interval_s
        self._shown = False
        self._last = -np.inf

    def due(self) -> bool:
        """Whether a new text would be shown now (callers skip formatting it otherwise)."""
        return time.monotonic() - self._last >= self.interval_s

    def show(self, text: str, *, force: bool = False) -> None:
        if not (force or self.due()):
            return
        self._last = time.monotonic()
        self.stream.write("\r" + text + ERASE_LINE)
        self.stream.flush()
        self._shown = True

    def clear(self) -> None:
        """Remove the line (the cursor is left at the start of the empty line)."""
        if self._shown:
            self.stream.write("\r" + ERASE_LINE)
            self.stream.flush()
            self._shown = False


def expected_steps(step: int, error_px: float, context: EpisodeContext) -> int:
    """The step at which the episode is expected to end, as seen at ``step`` with the feature
    error ``error_px`` [px]: the trajectory's end while it lasts (tracking ends there), then the
    steps the feedback's exponential decay ``e exp(-lambda_ t)`` needs to bring the error to
    ``servo.convergence_px`` (a lower estimate where the speed limits slow it; it grows as the
    episode goes on); never beyond the step budget ``max_steps``."""
    servo = context.scenario.servo
    end = 0 if context.trajectory is None else math.ceil(context.trajectory.duration / servo.dt)
    if step < end:
        return min(end + 1, context.max_steps)
    decay_s = math.log(max(error_px, servo.convergence_px) / servo.convergence_px) / servo.gain
    return min(step + math.ceil(decay_s / servo.dt) + 1, context.max_steps)


class EpisodeProgress:
    """``on_step`` callback: ``step 412/~1009  t 4.12 s  error 31.20 px  margin 24.1 px``, the
    step counted toward the episode's expected end (:func:`expected_steps`)."""

    def __init__(self, line: StatusLine | None = None) -> None:
        self.line = line or StatusLine()

    def __call__(self, record: StepRecord, context: EpisodeContext, last: bool = False) -> None:
        if not self.line.due():
            return
        cam = context.scenario.camera
        with np.errstate(invalid="ignore"):
            error = np.linalg.norm(record.uv_detected - context.uv_star, axis=1)
            margin = cam.margin(record.uv_detected)
        step = round(record.t / context.scenario.servo.dt)
        measured = np.isfinite(error).any()
        worst = f"{np.nanmax(error):6.2f} px" if measured else "     - px"
        least = f"{np.nanmin(margin):5.1f} px" if np.isfinite(margin).any() else "    - px"
        e = float(np.nanmax(error)) if measured else 0.0
        expected = expected_steps(step, e, context)
        of = f"{expected}" if expected == context.max_steps else f"~{expected}"
        self.line.show(
            f"{context.scenario.name} {context.controller}: step {step}/{of}  "
            f"t {record.t:6.2f} s  error {worst}  margin {least}"
        )

    def clear(self) -> None:
        self.line.clear()


class BenchProgress:
    """``[ 3/12]  25.0 %  elapsed 0:41  left ~2:03  last: paper planned converged``."""

    def __init__(self, total: int, stream: TextIO | None = None) -> None:
        self.total, self.done, self.start = total, 0, time.perf_counter()
        self.stream = stream or sys.stderr
        self.line = StatusLine(self.stream, interval_s=0.0) if self.stream.isatty() else None
        self._last_tenth = -1

    def step(self, row: dict) -> None:
        self.done += 1
        elapsed = time.perf_counter() - self.start
        left = elapsed / self.done * (self.total - self.done)
        count = f"[{self.done:>{len(str(self.total))}}/{self.total}] {100 * self.done / self.total:5.1f} %"
        text = (
            f"{count}  elapsed {_clock(elapsed)}  left ~{_clock(left)}  "
            f"last: {row['scenario']} {row['controller']} {row['status']}"
        )
        if self.line is not None:
            self.line.show(text)
        elif (tenth := 10 * self.done // self.total) != self._last_tenth:
            self._last_tenth = tenth
            print(text, file=self.stream, flush=True)

    def close(self) -> None:
        """End the line: kept when every episode is done, removed otherwise (interrupted)."""
        if self.line is not None:
            if self.done == self.total:
                print(file=self.stream, flush=True)
            else:
                self.line.clear()


def _clock(seconds: float) -> str:
    m, s = divmod(round(seconds), 60)
    return f"{m // 60}:{m % 60:02d}:{s:02d}" if m >= 60 else f"{m}:{s:02d}"
