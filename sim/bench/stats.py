"""Benchmark statistics: per controller (and per level of a sweep) from the episode rows."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import numpy as np

from vsplan.machine import describe_machine

__all__ = ["sorted_rows", "summarize"]


def sorted_rows(rows: Iterable[dict]) -> list[dict]:
    """Rows in a stable order: scenario, source, controller, sensor, sweep level."""
    return sorted(
        rows, key=lambda r: (r["scenario"] or "", r["source"], r["controller"], r["sensor"], r["sweep"] or "")
    )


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
            "median_peak_acceleration_m_s2": _median(
                r.get("peak_acceleration_m_s2") for r in mine if r["status"] == "converged"
            ),
            "median_final_feature_error_px": _median(
                r["final_feature_error_px"] for r in mine if r["success"]
            ),
            "control_ms": {
                "median": _median(r.get("control_ms_median") for r in mine),
                "max": max((r["control_ms_max"] for r in mine if r.get("control_ms_max")), default=None),
            },
            # how far the camera left a workspace box (None: no scenario with a box)
            "max_workspace_excess_m": max(
                (x for r in mine if (x := r.get("workspace_excess_m")) is not None), default=None
            ),
            "statuses": dict(sorted(statuses.items())),
            "errors": statuses.get("error", 0),
        }
    return controllers


def summarize(rows: Sequence[dict], order: Sequence[str], **info) -> dict:
    """Per controller (in ``order``): episodes, success rate, min margin (median, worst), median
    path ratio, median steps, the controller's time per step (median of the episodes' medians,
    the largest of any step) [ms], the farthest the camera left a workspace box [m], outcomes;
    and the same per level of a sweep."""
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
