"""Benchmark reports: ``episodes.csv``, ``summary.json`` and ``summary.md``, each written atomically."""

from __future__ import annotations

import csv
import io
from collections.abc import Iterable, Sequence
from pathlib import Path

from vsplan.io import atomic_write, write_json
from vsplan_sim.bench.stats import sorted_rows
from vsplan_sim.bench.tasks import COLUMNS

__all__ = ["episodes_csv", "summary_markdown", "write_outputs"]


def _table(controllers: dict) -> list[str]:
    """One row per controller; the column of how far the camera left the workspace box only
    where a scenario has a box."""
    boxed = any(c.get("max_workspace_excess_m") is not None for c in controllers.values())
    box_head, box_rule = (" farthest outside the box [m] |", "---|") if boxed else ("", "")
    lines = [
        "| controller | episodes | success rate | median min margin [px] | worst min margin [px] "
        "| median path ratio | median steps | median peak acceleration [m/s^2] | control [ms], median / max "
        f"|{box_head} outcomes |",
        "|---|---|---|---|---|---|---|---|---|" + box_rule + "---|",
    ]
    for name, c in controllers.items():
        outcomes = ", ".join(f"{k} {v}" for k, v in c["statuses"].items())
        margin, ms = c["min_margin_px"], c.get("control_ms", {})
        timing = f"{_fmt(ms.get('median'), 2)} / {_fmt(ms.get('max'), 2)}"
        cells = [
            name, str(c["episodes"]), f"{100 * c['success_rate']:.0f} %", _fmt(margin["median"], 1),
            _fmt(margin["worst"], 1), _fmt(c["median_path_ratio"], 3), _fmt(c["median_steps"], 0),
            _fmt(c.get("median_peak_acceleration_m_s2"), 2), timing,
            *([_fmt(c.get("max_workspace_excess_m"), 3)] if boxed else []), outcomes,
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
        lines += ["Success rate and worst true margin per level:", "",
                  "| level | " + " | ".join(summary["controllers"]) + " |",
                  "|---|" + "---|" * len(summary["controllers"])]  # fmt: skip
        for lvl, data in summary["levels"].items():
            rates = {
                c: f"{100 * v['success_rate']:.0f} %, {_fmt(v['min_margin_px']['worst'], 1)} px"
                for c, v in data["controllers"].items()
            }
            cells = [rates.get(c, "-") for c in summary["controllers"]]
            lines.append(f"| {lvl} | " + " | ".join(cells) + " |")
        lines += ["", "All levels together:", ""]
    lines += _table(summary["controllers"])
    return "\n".join(lines) + "\n"


def _fmt(x: float | None, digits: int) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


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
