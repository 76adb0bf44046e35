"""Run an episode and write its outputs (video, log), each atomically.

Interrupted (Ctrl-C, or SIGTERM turned into ``KeyboardInterrupt`` by the command line), the log
is written with the steps done so far and ``"complete": false``, and the unfinished video is
removed: each output is either absent or a complete file.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from vsplan.io import write_json
from vsplan.settings.records import Scenario
from vsplan_sim.episode import EpisodeContext, EpisodeInterrupted, EpisodeResult, StepRecord, run_episode
from vsplan_sim.log import episode_to_dict
from vsplan_sim.video import EpisodeVideo

__all__ = ["record_episode"]


def record_episode(
    scenario: Scenario,
    controller: str = "planned",
    *,
    sensor: str | None = None,
    video: str | Path | None = None,
    log: str | Path | None = None,
    progress: Callable[[StepRecord, EpisodeContext, bool], None] | None = None,
) -> EpisodeResult:
    """:func:`vsplan_sim.episode.run_episode`, writing a video (one frame per step) and a JSON log;
    ``progress`` is called after every step too (e.g. :class:`vsplan_sim.progress.EpisodeProgress`)."""
    recorder = EpisodeVideo(video, dt=scenario.servo.dt) if video else None
    observers = [f for f in (recorder, progress) if f is not None]

    def on_step(record: StepRecord, context: EpisodeContext, last: bool) -> None:
        for observe in observers:
            observe(record, context, last)

    try:
        result = run_episode(scenario, controller, sensor=sensor, on_step=on_step if observers else None)
    except EpisodeInterrupted as interrupted:
        if recorder is not None:
            recorder.close(keep=False)
        if log and interrupted.result.steps:
            write_json(log, episode_to_dict(interrupted.result, complete=False))
            interrupted.add_note(
                f"the {len(interrupted.result.steps)} steps done are in {log} (complete: false)"
            )
        raise
    except BaseException:
        if recorder is not None:
            recorder.close(keep=False)
        raise
    if recorder is not None:
        recorder.close()
    if log:
        write_json(log, episode_to_dict(result))
    return result
