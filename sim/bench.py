"""Benchmarks: every controller on every scenario as closed-loop episodes, in parallel.

Episodes run on local processes (``workers``, default the core count) or on an existing Dask
distributed cluster (``scheduler``, the optional extra ``cluster``); each is a pure function of
its task (scenario file, controller, sensor), so both give the same rows (but for wall times).
A failed episode (any exception) is a row with its error; the run goes on.

An episode succeeds when it converged, no feature was lost and every feature, detected and true,
kept the margin at every step.
"""

from __future__ import annotations

import concurrent.futures as cf
import csv
import io
import math
import multiprocessing
import os
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vsplan.io import atomic_write, write_json
from vsplan.machine import describe_machine

__all__ = ["COLUMNS", "EpisodeTask", "run_task", "run_tasks", "summarize", "tasks_for", "write_outputs"]

COLUMNS = (
    "scenario", "controller", "sensor", "success", "status", "min_margin_px", "final_feature_error_px",
    "path_ratio", "max_depth_m", "steps", "wall_time_s", "error", "min_margin_detected_px",
    "min_margin_true_px", "final_position_error_m", "final_rotation_error_rad", "path_length_m",
    "straight_line_length_m", "source",
)  # fmt: skip


@dataclass(frozen=True)
class EpisodeTask:
    """One episode: a scenario (built-in name or file), a controller and a sensor."""

    scenario: str
    controller: str
    sensor: str

    @property
    def key(self) -> tuple[str, str, str]:
        return (self.scenario, self.controller, self.sensor)


def run_task(task: EpisodeTask) -> dict:
    """Run one episode and return its row; an exception becomes the row's ``error``."""
    import sim  # noqa: F401  (MUJOCO_GL before MuJoCo loads, in a fresh worker)
    from sim.episode import run_episode, summary
    from vsplan.scenario import load_scenario

    start = time.perf_counter()
    row = {c: None for c in COLUMNS} | {
        "source": task.scenario,
        "controller": task.controller,
        "sensor": task.sensor,
    }
    try:
        scenario = load_scenario(task.scenario)
        row["scenario"] = scenario.name
        result = run_episode(scenario, task.controller, sensor=task.sensor)
        s = summary(result)
    except Exception as e:  # recorded, never raised: one failure does not stop a benchmark
        row.update(
            success=False,
            status="error",
            error=f"{type(e).__name__}: {e}",
            wall_time_s=time.perf_counter() - start,
        )
        row["scenario"] = row["scenario"] or Path(task.scenario).stem
        return row
    margins = [m for m in (s["min_margin_px"]["detected"], s["min_margin_px"]["true"]) if m is not None]
    min_margin = min(margins) if margins else None
    depth = max(
        float(r.T_wc.inverse().transform(scenario.target_points_world)[:, 2].max()) for r in result.steps
    )
    straight = s["straight_line_length_m"]
    row.update(
        success=bool(
            s["converged"] and min_margin is not None and min_margin >= scenario.constraints.margin_px
        ),
        status=s["status"],
        min_margin_px=min_margin,
        final_feature_error_px=s["final_feature_error_px"],
        path_ratio=s["path_length_m"] / straight if straight > 1e-3 else None,
        max_depth_m=depth,
        steps=s["steps"],
        wall_time_s=s["wall_time_s"],
        error="" if s["status"] in ("converged", "max_steps") else s["message"],
        min_margin_detected_px=s["min_margin_px"]["detected"],
        min_margin_true_px=s["min_margin_px"]["true"],
        final_position_error_m=s["final_position_error_m"],
        final_rotation_error_rad=s["final_rotation_error_rad"],
        path_length_m=s["path_length_m"],
        straight_line_length_m=straight,
    )
    return row


class Progress:
    """A progress line on stderr with the time left, updated in place on a terminal."""

    def __init__(self, total: int, stream=sys.stderr) -> None:
        self.total, self.done, self.start, self.stream = total, 0, time.perf_counter(), stream
        self.tty = stream.isatty()
        self._last_tenth = -1

    def step(self, row: dict) -> None:
        self.done += 1
        elapsed = time.perf_counter() - self.start
        left = elapsed / self.done * (self.total - self.done)
        count = f"[{self.done:>{len(str(self.total))}}/{self.total}] {100 * self.done / self.total:5.1f} %"
        line = (
            f"{count}  elapsed {_clock(elapsed)}  left ~{_clock(left)}  "
            f"last: {row['scenario']} {row['controller']} {row['status']}"
        )
        if self.tty:
            print(
                "\r" + line[:150].ljust(150),
                end="" if self.done < self.total else "\n",
                file=self.stream,
                flush=True,
            )
        elif (tenth := 10 * self.done // self.total) != self._last_tenth:
            self._last_tenth = tenth
            print(line, file=self.stream, flush=True)


def _clock(seconds: float) -> str:
    m, s = divmod(round(seconds), 60)
    return f"{m // 60}:{m % 60:02d}:{s:02d}" if m >= 60 else f"{m}:{s:02d}"


def run_tasks(
    tasks: Sequence[EpisodeTask],
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    on_row: Callable[[dict], None] | None = None,
) -> list[dict]:
    """Run ``tasks`` on ``workers`` local processes or on the Dask cluster at ``scheduler``."""
    rows = []
    for row in (
        _run_dask(tasks, scheduler) if scheduler else _run_local(tasks, workers or os.cpu_count() or 1)
    ):
        rows.append(row)
        if on_row is not None:
            on_row(row)
    return rows


def _run_local(tasks: Sequence[EpisodeTask], workers: int) -> Iterator[dict]:
    if workers <= 1:
        yield from map(run_task, tasks)
        return
    # spawn: each worker starts clean (no OpenGL context or MuJoCo state inherited by fork)
    with cf.ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = [pool.submit(run_task, t) for t in tasks]
        try:
            for f in cf.as_completed(futures):
                yield f.result()
        except BaseException:
            for f in futures:
                f.cancel()
            raise


def _run_dask(tasks: Sequence[EpisodeTask], scheduler: str) -> Iterator[dict]:
    try:
        from distributed import Client, as_completed
    except ImportError:
        from vsplan.errors import InputError

        raise InputError("--scheduler", scheduler, 'the Dask extra: pip install -e ".[cluster]"') from None
    with Client(scheduler, timeout="30s") as client:
        futures = client.map(run_task, list(tasks), pure=False)
        for f in as_completed(futures):
            yield f.result()


def _median(values: Iterable[float | None]) -> float | None:
    v = [x for x in values if x is not None and math.isfinite(x)]
    return float(np.median(v)) if v else None


def summarize(rows: Sequence[dict], **info) -> dict:
    """Per controller: episodes, success rate, min margin (median, worst), median path ratio, ..."""
    controllers = {}
    for name in dict.fromkeys(r["controller"] for r in rows):
        mine = [r for r in rows if r["controller"] == name]
        margins = [r["min_margin_px"] for r in mine if r["min_margin_px"] is not None]
        statuses = {}
        for r in mine:
            statuses[r["status"]] = statuses.get(r["status"], 0) + 1
        controllers[name] = {
            "episodes": len(mine),
            "successes": sum(bool(r["success"]) for r in mine),
            "success_rate": sum(bool(r["success"]) for r in mine) / len(mine),
            "min_margin_px": {"median": _median(margins), "worst": min(margins) if margins else None},
            "median_path_ratio": _median(r["path_ratio"] for r in mine),
            "median_steps": _median(r["steps"] for r in mine),
            "median_final_feature_error_px": _median(
                r["final_feature_error_px"] for r in mine if r["success"]
            ),
            "statuses": dict(sorted(statuses.items())),
            "errors": statuses.get("error", 0),
        }
    sensors = sorted({r["sensor"] for r in rows})
    return {"sensor": ",".join(sensors), "episodes": len(rows), "machine": describe_machine(), **info,
            "controllers": controllers}  # fmt: skip


def summary_markdown(summary: dict) -> str:
    lines = [
        f"Sensor: {summary['sensor']}. {summary['episodes']} episodes"
        + (f" on {summary['scenarios']} scenarios" if "scenarios" in summary else "")
        + (f", {summary['wall_time_s']:.0f} s wall" if "wall_time_s" in summary else "")
        + f". Machine: {summary['machine']}.",
        "",
        "| controller | episodes | success rate | median min margin [px] | worst min margin [px] "
        "| median path ratio | median steps | outcomes |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, c in summary["controllers"].items():
        outcomes = ", ".join(f"{k} {v}" for k, v in c["statuses"].items())
        margin = c["min_margin_px"]
        cells = [
            name, str(c["episodes"]), f"{100 * c['success_rate']:.0f} %", _fmt(margin["median"], 1),
            _fmt(margin["worst"], 1), _fmt(c["median_path_ratio"], 3), _fmt(c["median_steps"], 0), outcomes,
        ]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _fmt(x: float | None, digits: int) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


def sorted_rows(rows: Iterable[dict]) -> list[dict]:
    return sorted(rows, key=lambda r: (r["scenario"], r["source"], r["controller"], r["sensor"]))


def episodes_csv(rows: Iterable[dict]) -> str:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=COLUMNS, lineterminator="\n")
    writer.writeheader()
    for r in sorted_rows(rows):
        writer.writerow({k: ("" if r[k] is None else r[k]) for k in COLUMNS})
    return buffer.getvalue()


def write_outputs(out_dir: Path, rows: Sequence[dict], summary: dict) -> None:
    """``episodes.csv``, ``summary.json`` and ``summary.md`` in ``out_dir``, each atomically."""
    csv_text, md_text = episodes_csv(rows).encode(), summary_markdown(summary).encode()
    atomic_write(out_dir / "episodes.csv", lambda f: f.write(csv_text))
    write_json(out_dir / "summary.json", summary)
    atomic_write(out_dir / "summary.md", lambda f: f.write(md_text))


def tasks_for(scenarios: Sequence[str], controllers: Sequence[str], sensor: str) -> list[EpisodeTask]:
    return [EpisodeTask(s, c, sensor) for s in scenarios for c in controllers]
