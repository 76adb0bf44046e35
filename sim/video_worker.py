"""The process that draws and encodes an episode's video: ``python -m vsplan_sim.video_worker``, started by
:class:`vsplan_sim.video.EpisodeVideo`. Reads pickled messages from stdin: ``(path, fps, inputs)``
(:class:`~vsplan_sim.video_drawing.VideoInputs`), then :class:`~vsplan_sim.video_drawing.VideoFrame` s until
``None`` (the end mark), and writes the video to ``path`` (:class:`~vsplan_sim.video_writer.VideoWriter`,
atomically; vsplan renames it into place).

The worker runs on the CPUs other than the one vsplan's loop was on when it started it (Linux;
the loop is left free): on this project's 2-core machine, left to the scheduler, the worker
and its ffmpeg shared the loop's core often enough to make a control step 3.59 ms instead of
2.69 ms (``scripts/bench_loop.py --video``, one run each).

Exit codes: 0 written; 1 discarded (SIGTERM, or stdin ended without the end mark: vsplan
stopped), its files removed; 3 failed, the reason as the last line on stderr.
"""

from __future__ import annotations

import os
import pickle
import signal
import sys
from pathlib import Path

from vsplan.errors import OutputError
from vsplan_sim.video_drawing import FrameDrawer
from vsplan_sim.video_writer import VideoWriter

__all__ = ["serve"]


class _Discarded(BaseException):
    """SIGTERM in the worker: discard the video."""


def _terminate(signum: int, frame: object) -> None:
    raise _Discarded


def _leave_the_loops_cpu() -> None:
    """Run on the CPUs allowed but the one the parent (the loop) was last on; nothing where the
    kernel does not say (not Linux) or only one CPU is allowed."""
    try:
        cpus = os.sched_getaffinity(0)
        stat = Path(f"/proc/{os.getppid()}/stat").read_text()
        loop_cpu = int(stat.rsplit(")", 1)[1].split()[36])  # field 39, "processor"
        if len(cpus) > 1 and loop_cpu in cpus:
            os.sched_setaffinity(0, cpus - {loop_cpu})
    except (AttributeError, OSError, ValueError, IndexError):
        return


def serve() -> int:
    """The worker's main; returns the exit code (module docstring)."""
    signal.signal(signal.SIGTERM, _terminate)
    _leave_the_loops_cpu()
    writer = drawer = None
    stream = sys.stdin.buffer
    try:
        path, fps, inputs = pickle.load(stream)
        writer = VideoWriter(path, fps)
        drawer = FrameDrawer(inputs)
        while (frame := pickle.load(stream)) is not None:
            writer.append(drawer.draw(frame))
        writer.close()
        return 0
    except (_Discarded, EOFError):
        if writer is not None:
            writer.close(keep=False)
        return 1
    except Exception as e:
        if writer is not None:
            writer.close(keep=False)
        print(e.reason if isinstance(e, OutputError) else f"{type(e).__name__}: {e}", file=sys.stderr)
        return 3
    finally:
        if drawer is not None:
            drawer.close()


if __name__ == "__main__":
    raise SystemExit(serve())
