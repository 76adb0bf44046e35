"""Benchmarks: every controller on every scenario as closed-loop episodes, in parallel.

Episodes run on local processes (``workers``, default the core count) or on an existing Dask
distributed cluster (``scheduler``, the optional extra ``cluster``); each is a pure function of
its task (scenario file, controller, sensor), so both give the same rows (but for wall times).
A failed episode (any exception) is a row with its error; the run goes on.

Crash safety: every finished episode is appended at once to ``episodes.jsonl`` in the output
directory (a line per episode, flushed and synced), the run's definition is kept in
``bench.json``, and the outputs (``episodes.csv``, ``summary.json``, ``summary.md``) are written
atomically, at the end or, marked ``"complete": false``, when the run is interrupted.
``vsplan bench --resume DIR`` runs only the episodes that are not in the journal yet.

An episode succeeds when it converged, no feature was lost and every true feature (the exact
projection of the target) kept the margin at every step; ``min_margin_px`` is that least true
margin, ``min_margin_detected_px`` the least margin of the measured features (noise included).
"""

from __future__ import annotations

import csv
import io
import json
import math
import multiprocessing
import os
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vsplan.io import atomic_write, jsonable, write_json
from vsplan.machine import describe_machine

__all__ = [
    "COLUMNS", "BenchSpec", "EpisodeTask", "Journal", "run_benchmark", "run_task", "run_tasks", "summarize",
    "summary_markdown", "tasks_for", "write_outputs",
]  # fmt: skip

COLUMNS = (
    "scenario", "controller", "sensor", "sweep", "success", "status", "min_margin_px",
    "final_feature_error_px", "path_ratio", "max_depth_m", "steps", "wall_time_s", "error",
    "min_margin_detected_px", "final_position_error_m", "final_rotation_error_rad", "path_length_m",
    "straight_line_length_m", "source",
)  # fmt: skip


@dataclass(frozen=True)
class EpisodeTask:
    """One episode: a scenario (built-in name or file), a controller, a sensor, and the settings
    a sweep overrides (``sweep`` is their label, e.g. ``"sensor.noise_px=0.5"``)."""

    scenario: str
    controller: str
    sensor: str
    sweep: str = ""
    overrides: tuple[tuple[str, object], ...] = ()

    @property
    def key(self) -> tuple[str, str, str, str]:
        return (self.scenario, self.controller, self.sensor, self.sweep)


def row_key(row: dict) -> tuple[str, str, str, str]:
    return (row["source"], row["controller"], row["sensor"], row.get("sweep") or "")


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
        "sweep": task.sweep,
    }
    try:
        scenario = load_scenario(task.scenario, dict(task.overrides))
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
    min_margin = s["min_margin_px"]["true"]  # success is judged on the true features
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


def _ignore_sigint() -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle


def _run_local(tasks: Sequence[EpisodeTask], workers: int) -> Iterator[dict]:
    if workers <= 1:
        yield from map(run_task, tasks)
        return
    # spawn: each worker starts clean (no OpenGL context or MuJoCo state inherited by fork)
    pool = multiprocessing.get_context("spawn").Pool(workers, initializer=_ignore_sigint)
    try:
        yield from pool.imap_unordered(run_task, tasks, chunksize=1)
        pool.close()
    except BaseException:
        pool.terminate()  # interrupted: stop the running episodes now
        raise
    finally:
        pool.join()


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


def _per_controller(rows: Sequence[dict], order: Sequence[str]) -> dict:
    controllers = {}
    for name in [c for c in order if any(r["controller"] == c for r in rows)]:
        mine = [r for r in rows if r["controller"] == name]
        margins = [r["min_margin_px"] for r in mine if r["min_margin_px"] is not None]
        statuses: dict[str, int] = {}
        for r in mine:
            statuses[r["status"]] = statuses.get(r["status"], 0) + 1
        successes = sum(bool(r["success"]) for r in mine)
        controllers[name] = {
            "episodes": len(mine),
            "successes": successes,
            "success_rate": successes / len(mine),
            "min_margin_px": {"median": _median(margins), "worst": min(margins) if margins else None},
            # path ratio of the episodes that reached the goal (a lost one stops part of the way)
            "median_path_ratio": _median(r["path_ratio"] for r in mine if r["status"] == "converged"),
            "median_steps": _median(r["steps"] for r in mine),
            "median_final_feature_error_px": _median(
                r["final_feature_error_px"] for r in mine if r["success"]
            ),
            "statuses": dict(sorted(statuses.items())),
            "errors": statuses.get("error", 0),
        }
    return controllers


def summarize(rows: Sequence[dict], order: Sequence[str], **info) -> dict:
    """Per controller (in ``order``): episodes, success rate, min margin (median, worst), median
    path ratio, median steps, outcomes; and the same per level of a sweep."""
    rows = sorted_rows(rows)
    out = {
        "sensor": ",".join(sorted({r["sensor"] for r in rows})),
        "episodes": len(rows),
        "machine": describe_machine(),
        **info,
        "controllers": _per_controller(rows, order),
    }
    levels = list(dict.fromkeys(r["sweep"] or "" for r in rows))
    if levels != [""]:
        out["levels"] = {
            lvl: {"controllers": _per_controller([r for r in rows if r["sweep"] == lvl], order)}
            for lvl in levels
        }
    return out


def _table(controllers: dict) -> list[str]:
    lines = [
        "| controller | episodes | success rate | median min margin [px] | worst min margin [px] "
        "| median path ratio | median steps | outcomes |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, c in controllers.items():
        outcomes = ", ".join(f"{k} {v}" for k, v in c["statuses"].items())
        margin = c["min_margin_px"]
        cells = [
            name, str(c["episodes"]), f"{100 * c['success_rate']:.0f} %", _fmt(margin["median"], 1),
            _fmt(margin["worst"], 1), _fmt(c["median_path_ratio"], 3), _fmt(c["median_steps"], 0), outcomes,
        ]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def summary_markdown(summary: dict) -> str:
    head = (
        f"Sensor: {summary['sensor']}. {summary['episodes']} episodes"
        + (f" on {summary['scenarios']} scenarios" if "scenarios" in summary else "")
        + (f", {summary['wall_time_s']:.0f} s wall" if "wall_time_s" in summary else "")
        + f". Machine: {summary['machine']}."
    )
    if summary.get("complete") is False:
        head += f" INCOMPLETE: {summary['episodes']} of {summary.get('planned_episodes', '?')} episodes."
    lines = [head, ""]
    if "levels" in summary:
        lines += ["Success rate per level:", "", "| level | " + " | ".join(summary["controllers"]) + " |",
                  "|---|" + "---|" * len(summary["controllers"])]  # fmt: skip
        for lvl, data in summary["levels"].items():
            rates = {c: f"{100 * v['success_rate']:.0f} %" for c, v in data["controllers"].items()}
            cells = [rates.get(c, "-") for c in summary["controllers"]]
            lines.append(f"| {lvl} | " + " | ".join(cells) + " |")
        lines += ["", "All levels together:", ""]
    lines += _table(summary["controllers"])
    return "\n".join(lines) + "\n"


def _fmt(x: float | None, digits: int) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


def sorted_rows(rows: Iterable[dict]) -> list[dict]:
    return sorted(
        rows, key=lambda r: (r["scenario"] or "", r["source"], r["controller"], r["sensor"], r["sweep"] or "")
    )


def episodes_csv(rows: Iterable[dict]) -> str:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=COLUMNS, lineterminator="\n")
    writer.writeheader()
    for r in sorted_rows(rows):
        writer.writerow({k: ("" if r.get(k) is None else r[k]) for k in COLUMNS})
    return buffer.getvalue()


def write_outputs(out_dir: Path, rows: Sequence[dict], summary: dict) -> None:
    """``episodes.csv``, ``summary.json`` and ``summary.md`` in ``out_dir``, each atomically."""
    csv_text, md_text = episodes_csv(rows).encode(), summary_markdown(summary).encode()
    atomic_write(out_dir / "episodes.csv", lambda f: f.write(csv_text))
    write_json(out_dir / "summary.json", summary)
    atomic_write(out_dir / "summary.md", lambda f: f.write(md_text))


class Journal:
    """``episodes.jsonl``: one finished episode per line, appended, flushed and synced at once, so
    that an interrupted or killed run keeps every episode it finished."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def rows(self) -> list[dict]:
        """The rows written so far (a last line cut short by a crash is ignored), once each."""
        if not self.path.exists():
            return []
        rows: dict[tuple, dict] = {}
        for line in self.path.read_text().splitlines():
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue
            rows.setdefault(row_key(row), row)
        return list(rows.values())

    def append(self, row: dict) -> None:
        with open(self.path, "a", encoding="utf-8") as f:
            f.write(json.dumps(jsonable(row)) + "\n")
            f.flush()
            os.fsync(f.fileno())


def tasks_for(
    scenarios: Sequence[str],
    controllers: Sequence[str],
    sensor: str,
    sweep: tuple[str, Sequence] | None = None,
) -> list[EpisodeTask]:
    """Every controller on every scenario (at every level of ``sweep = (field, values)``)."""
    levels = [("", ())] if sweep is None else [(f"{sweep[0]}={v}", ((sweep[0], v),)) for v in sweep[1]]
    return [
        EpisodeTask(s, c, sensor, label, overrides)
        for label, overrides in levels
        for s in scenarios
        for c in controllers
    ]


@dataclass(frozen=True)
class BenchSpec:
    """What a benchmark runs: scenarios (built-in names or files), controllers, sensor, sweep."""

    sources: tuple[str, ...]
    controllers: tuple[str, ...]
    sensor: str
    sweep: tuple[str, tuple] | None = None

    def tasks(self) -> list[EpisodeTask]:
        return tasks_for(self.sources, self.controllers, self.sensor, self.sweep)

    def to_dict(self) -> dict:
        sweep = None if self.sweep is None else {"field": self.sweep[0], "values": list(self.sweep[1])}
        return {
            "sources": list(self.sources),
            "controllers": list(self.controllers),
            "sensor": self.sensor,
            "sweep": sweep,
        }

    @classmethod
    def from_dict(cls, d: dict) -> BenchSpec:
        sweep = None if d.get("sweep") is None else (d["sweep"]["field"], tuple(d["sweep"]["values"]))
        return cls(tuple(d["sources"]), tuple(d["controllers"]), d["sensor"], sweep)


def run_benchmark(
    spec: BenchSpec,
    out: Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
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
    bar = Progress(len(todo)) if progress and todo else None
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
        run_tasks(todo, workers=workers, scheduler=scheduler, on_row=on_row)
    except KeyboardInterrupt:
        _write(out, rows(), spec, info | {"complete": False, "wall_time_s": time.perf_counter() - start})
        raise
    return _write(out, rows(), spec, info | {"complete": True, "wall_time_s": time.perf_counter() - start})


def _write(out: Path, rows: list[dict], spec: BenchSpec, info: dict) -> dict:
    scenarios = len({r["source"] for r in rows})
    summary = summarize(rows, spec.controllers, scenarios=scenarios, **info)
    write_outputs(out, rows, summary)
    return summary
