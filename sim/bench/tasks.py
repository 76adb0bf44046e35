"""What a benchmark runs: episode tasks, the run's definition, and one episode turned into a row.

An episode is a pure function of its task (scenario file, controller, sensor, sweep overrides:
the values of one level of the swept fields, or of a grid of several):
local processes and a Dask cluster give the same rows but for wall times. A failed episode (any
exception) is a row with status ``error`` and its message; the run goes on.

An episode succeeds when it converged, no feature was lost and every true feature (the exact
projection of the target) kept the margin at every step; ``min_margin_px`` is that least true
margin, ``min_margin_detected_px`` the least margin of the measured features (noise included).
``control_ms_median`` and ``control_ms_max`` are the controller's own computation per control
step [ms] (:class:`vsplan.controllers.base.Controller`), ``slack_steps`` the periods in which
``cbf`` or ``vpc`` needed their slack, ``peak_acceleration_m_s2`` the largest acceleration of the
camera centre (second differences of its positions per control period), ``saturated_steps`` the
periods whose twist the speed limits scaled down.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

__all__ = ["COLUMNS", "BenchSpec", "EpisodeTask", "Sweep", "row_key", "run_task", "sweep_levels", "tasks_for"]

COLUMNS = (
    "scenario", "controller", "sensor", "sweep", "success", "status", "min_margin_px",
    "final_feature_error_px", "path_ratio", "max_depth_m", "steps", "wall_time_s", "error",
    "min_margin_detected_px", "final_position_error_m", "final_rotation_error_rad", "path_length_m",
    "straight_line_length_m", "min_joint_margin_rad", "source", "control_ms_median", "control_ms_max",
    "slack_steps", "peak_acceleration_m_s2", "workspace_excess_m", "saturated_steps",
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
    from vsplan_sim.episode import run_episode, summary
    from vsplan_sim.teach import load_scenario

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
        (float(r.T_wc.inverse().transform(scenario.target_points_world)[:, 2].max()) for r in result.steps),
        default=None,  # an episode whose teaching failed has no step
    )
    straight = s["straight_line_length_m"]
    row.update(
        success=bool(
            s["converged"]
            and min_margin is not None
            and min_margin >= scenario.constraints.margin_px
            and (
                s["min_joint_margin_rad"] is None or s["min_joint_margin_rad"] >= 0.0
            )  # no joint left its range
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
        min_joint_margin_rad=s["min_joint_margin_rad"],
        control_ms_median=(s["control_law_ms"] or {}).get("median"),
        control_ms_max=(s["control_law_ms"] or {}).get("max"),
        slack_steps=s["controller_stats"].get("slack_steps"),
        peak_acceleration_m_s2=s["peak_acceleration_m_s2"],
        workspace_excess_m=s["workspace_excess_m"],
        saturated_steps=s["saturated_steps"],
    )
    return row


#: What a benchmark sweeps: ``(field, values)`` pairs, e.g. ``(("sensor.noise_px", (0, 1)),)``;
#: several make a grid of every combination; none, one level without overrides.
Sweep = tuple[tuple[str, tuple], ...]


def sweep_levels(sweep: Sweep) -> list[tuple[str, tuple[tuple[str, object], ...]]]:
    """The levels of ``sweep``: each its label (``"sensor.noise_px=0.5"``; in a grid the fields'
    labels joined by spaces, in the order given) and its overrides, the first field slowest."""
    grid = itertools.product(*[[(field, v) for v in values] for field, values in sweep])
    return [(" ".join(f"{f}={v}" for f, v in level), level) for level in grid]


def tasks_for(
    scenarios: Sequence[str], controllers: Sequence[str], sensor: str, sweep: Sweep = ()
) -> list[EpisodeTask]:
    """Every controller on every scenario, at every level of ``sweep``."""
    return [
        EpisodeTask(s, c, sensor, label, overrides)
        for label, overrides in sweep_levels(sweep)
        for s in scenarios
        for c in controllers
    ]


@dataclass(frozen=True)
class BenchSpec:
    """What a benchmark runs: scenarios (built-in names or files), controllers, sensor, sweep."""

    sources: tuple[str, ...]
    controllers: tuple[str, ...]
    sensor: str
    sweep: Sweep = ()

    def tasks(self) -> list[EpisodeTask]:
        return tasks_for(self.sources, self.controllers, self.sensor, self.sweep)

    def to_dict(self) -> dict:
        """``sweep``: ``None``, or a list of ``{"field", "values"}`` (one per swept field)."""
        sweep = [{"field": f, "values": list(v)} for f, v in self.sweep] or None
        return {
            "sources": list(self.sources),
            "controllers": list(self.controllers),
            "sensor": self.sensor,
            "sweep": sweep,
        }

    @classmethod
    def from_dict(cls, d: dict) -> BenchSpec:
        """The spec of :meth:`to_dict` (and of a ``bench.json`` before grids: one sweep's dict)."""
        sweep = d.get("sweep") or []
        pairs = [sweep] if isinstance(sweep, dict) else sweep
        return cls(
            tuple(d["sources"]), tuple(d["controllers"]), d["sensor"],
            tuple((p["field"], tuple(p["values"])) for p in pairs),
        )  # fmt: skip
