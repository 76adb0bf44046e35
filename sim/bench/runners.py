"""Where benchmark episodes run: local worker processes, or an existing Dask distributed cluster.

Both yield the rows as episodes finish (in no particular order). Local workers are spawned (each
starts clean: no OpenGL context or MuJoCo state inherited by fork) with SIGINT ignored, from
their first instruction on: Ctrl-C on the terminal reaches the whole process group, and it is
the parent's to handle (it stops the pool and writes what is complete).
"""

from __future__ import annotations

import multiprocessing
import os
import signal
from collections.abc import Callable, Iterator, Sequence

from vsplan.errors import DependencyError, InputError
from vsplan_sim.bench.tasks import EpisodeTask, run_task

__all__ = ["run_tasks"]


def run_tasks(
    tasks: Sequence[EpisodeTask],
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    scheduler_timeout_s: float = 10.0,
    on_row: Callable[[dict], None] | None = None,
) -> list[dict]:
    """Run ``tasks`` on ``workers`` local processes or on the Dask cluster at ``scheduler``
    (which must answer within ``scheduler_timeout_s``); the rows, ``on_row`` called on each."""
    rows = []
    source = (
        _run_dask(tasks, scheduler, scheduler_timeout_s)
        if scheduler
        else _run_local(tasks, workers or os.cpu_count() or 1)
    )
    for row in source:
        rows.append(row)
        if on_row is not None:
            on_row(row)
    return rows


def _run_local(tasks: Sequence[EpisodeTask], workers: int) -> Iterator[dict]:
    if workers <= 1:
        yield from map(run_task, tasks)
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)  # inherited by the workers
    try:
        pool = multiprocessing.get_context("spawn").Pool(workers)
    finally:
        signal.signal(signal.SIGINT, previous)
    try:
        yield from pool.imap_unordered(run_task, tasks, chunksize=1)
        pool.close()
    except BaseException:
        pool.terminate()  # interrupted: stop the running episodes now
        raise
    finally:
        pool.join()


def _run_dask(tasks: Sequence[EpisodeTask], scheduler: str, timeout_s: float) -> Iterator[dict]:
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise DependencyError('vsplan bench --scheduler needs Dask: pip install -e ".[cluster]"') from None
    try:
        client = Client(scheduler, timeout=f"{timeout_s}s")
    except (OSError, TimeoutError, ValueError) as e:
        reason = "no answer" if isinstance(e, OSError | TimeoutError) else f"not an address ({e})"
        raise InputError(
            "--scheduler",
            scheduler,
            f"the address of a running Dask scheduler ({reason} within {timeout_s:g} s)",
        ) from None
    with client:
        futures = client.map(run_task, list(tasks), pure=False)
        for f in as_completed(futures):
            yield f.result()
