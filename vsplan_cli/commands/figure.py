"""``vsplan figure``: the paper's Fig. 7 of a scenario, or the figure of run logs."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from vsplan.errors import InputError
from vsplan.io import check_output_path
from vsplan.planning.uncertainty import plan_scenario
from vsplan_cli import EXIT_OK
from vsplan_cli.commands.common import (
    load_scenario,
)

__all__ = ["main"]


def main(args: argparse.Namespace) -> int:
    from vsplan.figures import FIGURE_SUFFIXES, fig7, require_matplotlib, run_figure, run_labels

    out = check_output_path(args.out, "--out", FIGURE_SUFFIXES, "the figure's format follows it")
    require_matplotlib()
    found = [(spec, _log_in(spec)) for spec in args.inputs]
    logs = [log for _, log in found if log is not None]
    if logs:
        if len(logs) != len(found):
            scenario = next(spec for spec, log in found if log is None)
            raise InputError(
                "SCENARIO|LOG.json", scenario, "logs only (a scenario's Fig. 7 is a figure of its own)"
            )
        labels = run_labels(logs, [Path(spec).stem for spec, _ in found])
        scenarios = dict.fromkeys(str(log.get("scenario")) for log in logs)  # in order, once each
        run_figure(logs, out, title=f"{', '.join(scenarios)}: {', '.join(labels)}", labels=labels)
    else:
        if len(args.inputs) > 1:
            raise InputError("SCENARIO", " ".join(args.inputs), "one scenario (or several logs)")
        scenario = load_scenario(args.inputs[0])
        fig7(plan_scenario(scenario), out, title=f"{scenario.name}: {scenario.description}")
    print(f"figure written to {out}")
    return EXIT_OK


def _log_in(spec: str) -> dict | None:
    """The run log in ``spec`` (a JSON file holding a run's steps, ``vsplan run --log``), checked
    to hold what a run figure draws; ``None`` when ``spec`` is no log (a scenario)."""
    path = Path(spec)
    if path.suffix.lower() != ".json" or not path.is_file():
        return None
    try:
        log = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(log, dict) or "steps" not in log:
        return None
    missing = [key for key in ("camera", "uv_star", "margin_px", "target_points_world") if key not in log]
    if missing or not log["steps"]:
        what = f"no {missing[0]}" if missing else "no steps"
        raise InputError("LOG.json", spec, f"a log written by vsplan run --log ({what})")
    return log
