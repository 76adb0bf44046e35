"""Keeping the margin under calibration and depth error: controllers on random scenarios, with the
default (stated) uncertainties and no hand-set margin.

    python scripts/bench_uncertainty.py [--n 100] [--seed 1] [--robot free] [--controllers planned,ibvs,pbvs]
        [--conditions none,calibration,depth,all] [--sensor render] [--workers N] [--out DIR]

``--robot varied``: the random scenarios of varied image sizes, ``fx != fy``, off-centre
principal points and planar targets (:mod:`vsplan.generate`).

Conditions (what is wrong with the controller's model):

- ``none``: nothing;
- ``calibration``: its fx, fy, cx, cy 5 % too large (``faults.calibration_error = 0.05``);
- ``depth``: its depths 10 % too large (``faults.depth_error = 0.1``);
- ``all``: both, and 1 px of pixel noise (``sensor.noise_px = 1``).

Prints, per condition and controller: success (converged with every true feature >= the
margin at every step), the worst true margin, the median path ratio of the converged episodes
(camera path / straight line) and the outcomes; the rows go to ``OUT/episodes.jsonl`` as they
finish and the summary to ``OUT/summary.json``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from vsplan.controllers import CONTROLLERS
from vsplan.generate import ROBOT_FAMILIES, write_random_scenarios
from vsplan.io import atomic_write
from vsplan.scenario import SENSOR_TYPES
from vsplan_cli.script import choices_list, positive_int, run_script
from vsplan_sim.bench.runners import run_tasks
from vsplan_sim.bench.stats import summarize
from vsplan_sim.bench.tasks import EpisodeTask

CONDITIONS: dict[str, tuple[tuple[str, object], ...]] = {
    "none": (),
    "calibration": (("faults.calibration_error", 0.05),),
    "depth": (("faults.depth_error", 0.1),),
    "all": (("faults.calibration_error", 0.05), ("faults.depth_error", 0.1), ("sensor.noise_px", 1.0)),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=positive_int, default=100, help="random scenarios (default 100)")
    parser.add_argument("--seed", type=int, default=1, help="their seed (default 1)")
    parser.add_argument("--robot", default="free", choices=ROBOT_FAMILIES, help="their family (default free)")
    parser.add_argument("--controllers", type=choices_list(tuple(CONTROLLERS)), default="planned,ibvs,pbvs")
    parser.add_argument("--conditions", type=choices_list(tuple(CONDITIONS)), default=",".join(CONDITIONS))
    parser.add_argument("--sensor", default="render", choices=SENSOR_TYPES)
    parser.add_argument("--workers", type=positive_int)
    parser.add_argument("--out", default="bench_uncertainty")
    args = parser.parse_args()
    out = Path(args.out)
    (out / "scenarios").mkdir(parents=True, exist_ok=True)
    paths = write_random_scenarios(args.n, args.seed, out / "scenarios", args.robot)
    controllers = args.controllers
    tasks = [
        EpisodeTask(str(p), c, args.sensor, condition, CONDITIONS[condition])
        for condition in args.conditions
        for p in paths
        for c in controllers
    ]
    start = time.perf_counter()
    with open(out / "episodes.jsonl", "a") as journal:

        def record(row: dict) -> None:
            journal.write(json.dumps(row) + "\n")
            journal.flush()

        rows = run_tasks(tasks, workers=args.workers, on_row=record)
    summary = summarize(rows, controllers, wall_time_s=time.perf_counter() - start)
    atomic_write(out / "summary.json", lambda f: f.write(json.dumps(summary, indent=2).encode()))
    print(f"{summary['machine']}; {len(rows)} episodes, {summary['wall_time_s']:.0f} s, sensor {args.sensor}")
    print("condition | controller | success | worst true margin [px] | median path ratio | outcomes")
    for condition, level in summary.get("levels", {"": summary}).items():
        for name, c in level["controllers"].items():
            ratio, worst = c["median_path_ratio"], c["min_margin_px"]["worst"]
            print(
                f"{condition} | {name} | {c['successes']}/{c['episodes']} | {worst:.1f} | "
                f"{'-' if ratio is None else f'{ratio:.3f}'} | {c['statuses']}"
            )


if __name__ == "__main__":
    run_script(main)
