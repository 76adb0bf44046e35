"""The process that draws and encodes an episode's video: ``python -m sim.video_worker``, started by
:class:`sim.video.EpisodeVideo`. Reads pickled messages from stdin: ``(path, fps, inputs)``
(:class:`~sim.video_drawing.VideoInputs`), then :class:`~sim.video_drawing.VideoFrame` s until
``None`` (the end mark), and writes the video to ``path`` (:class:`~sim.video_writer.VideoWriter`,
atomically; vsplan renames it into place).

Exit codes: 0 written; 1 discarded (SIGTERM, or stdin ended without the end mark: vsplan
stopped), its files removed; 3 failed, the reason as the last line on stderr.
"""

from __future__ import annotations

import pickle
import signal
import sys

from sim.video_drawing import FrameDrawer
from sim.video_writer import VideoWriter
from vsplan.errors import OutputError

__all__ = ["serve"]


class _Discarded(BaseException):
    """SIGTERM in the worker: discard the video."""


def _terminate(signum: int, frame: object) -> None:
    raise _Discarded


def serve() -> int:
    """The worker's main; returns the exit code (module docstring)."""
    signal.signal(signal.SIGTERM, _terminate)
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
