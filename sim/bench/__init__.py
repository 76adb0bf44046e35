"""Benchmarks: every controller on every scenario as closed-loop episodes, in parallel.

One job per module: :mod:`~vsplan_sim.bench.tasks` (what runs, and one episode as a row),
:mod:`~vsplan_sim.bench.runners` (local processes, Dask), :mod:`~vsplan_sim.bench.journal` (the record
of finished episodes), :mod:`~vsplan_sim.bench.stats` (per-controller statistics),
:mod:`~vsplan_sim.bench.reports` (CSV, JSON, Markdown) and :mod:`~vsplan_sim.bench.run` (a whole run,
resumable).
"""

from vsplan_sim.bench.journal import Journal
from vsplan_sim.bench.reports import episodes_csv, summary_markdown, write_outputs
from vsplan_sim.bench.run import earlier_outputs, remove_outputs, run_benchmark
from vsplan_sim.bench.runners import run_tasks
from vsplan_sim.bench.stats import summarize
from vsplan_sim.bench.tasks import (
    COLUMNS,
    BenchSpec,
    EpisodeTask,
    Sweep,
    row_key,
    run_task,
    sweep_levels,
    tasks_for,
)

__all__ = [
    "COLUMNS", "BenchSpec", "EpisodeTask", "Journal", "Sweep", "earlier_outputs", "episodes_csv",
    "remove_outputs", "row_key", "run_benchmark",
    "run_task", "run_tasks", "summarize", "summary_markdown", "sweep_levels", "tasks_for", "write_outputs",
]  # fmt: skip
