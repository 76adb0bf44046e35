"""A benchmark run: the tasks of a :class:`~vsplan_sim.bench.tasks.BenchSpec` into an output directory.

Crash safety: every finished episode is appended at once to the journal ``episodes.jsonl``
(:mod:`vsplan_sim.bench.journal`), the run's definition is kept in ``bench.json``, and the reports
(:mod:`vsplan_sim.bench.reports`) are derived from the journal, at the end or, marked
``"complete": false``, when the run is interrupted. ``vsplan bench --resume DIR`` runs only the
episodes that are not in the journal yet.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

from vsplan.io import write_json
from vsplan_sim.bench.journal import Journal
from vsplan_sim.bench.reports import write_outputs
from vsplan_sim.bench.runners import run_tasks
from vsplan_sim.bench.stats import summarize
from vsplan_sim.bench.tasks import BenchSpec, row_key
from vsplan_sim.progress import BenchProgress

__all__ = ["OUTPUT_FILES", "earlier_outputs", "remove_outputs", "run_benchmark"]

#: The files a benchmark writes in its directory (the random scenarios go to ``scenarios/``).
OUTPUT_FILES = ("bench.json", "episodes.jsonl", "episodes.csv", "summary.json", "summary.md", "summary.png")


def earlier_outputs(out: Path) -> list[str]:
    """The names of :data:`OUTPUT_FILES` that an earlier benchmark left in ``out``."""
    return [name for name in OUTPUT_FILES if (out / name).exists()]


def remove_outputs(out: Path) -> None:
    """Remove an earlier benchmark's :data:`OUTPUT_FILES` from ``out`` (``--overwrite``)."""
    for name in OUTPUT_FILES:
        (out / name).unlink(missing_ok=True)


def run_benchmark(
    spec: BenchSpec,
    out: Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    scheduler_timeout_s: float = 10.0,
    progress: bool = True,
) -> dict:
    """Run ``spec`` into ``out`` (resuming from its journal), write the outputs, return the summary.

    Ctrl-C (or SIGTERM turned into ``KeyboardInterrupt``) writes the outputs of the episodes done
    so far, marked ``"complete": false``, and re-raises.
    """
    write_json(out / "bench.json", spec.to_dict())
    journal = Journal(out / "episodes.jsonl")
    tasks = spec.tasks()
    keys = {t.key for t in tasks}
    done = {row_key(r) for r in journal.rows()} & keys
    todo = [t for t in tasks if t.key not in done]
    bar = BenchProgress(len(todo), sys.stderr) if progress and todo else None
    start = time.perf_counter()

    def on_row(row: dict) -> None:
        journal.append(row)
        if bar is not None:
            bar.step(row)

    def rows() -> list[dict]:  # the journal is the record: outputs always agree with it
        return [r for r in journal.rows() if row_key(r) in keys]

    info = {
        "planned_episodes": len(tasks),
        "resumed_episodes": len(done),
        "workers": None if scheduler else (workers or os.cpu_count()),
        "scheduler": scheduler,
        "sweep": spec.to_dict()["sweep"],
    }
    try:
        run_tasks(
            todo, workers=workers, scheduler=scheduler, scheduler_timeout_s=scheduler_timeout_s, on_row=on_row
        )
    except KeyboardInterrupt as interrupted:
        done = rows()
        _write(out, done, spec, info | {"complete": False, "wall_time_s": time.perf_counter() - start})
        interrupted.add_note(
            f"the {len(done)} episodes done are in {out} (complete: false); "
            f"finish with vsplan bench --resume {out}"
        )
        raise
    finally:
        if bar is not None:
            bar.close()
    return _write(out, rows(), spec, info | {"complete": True, "wall_time_s": time.perf_counter() - start})


def _write(out: Path, rows: list[dict], spec: BenchSpec, info: dict) -> dict:
    scenarios = len({r["source"] for r in rows})
    summary = summarize(rows, spec.controllers, scenarios=scenarios, **info)
    write_outputs(out, rows, summary)
    return summary
