"""The two planning methods side by side on random scenarios: the paper's waypoint-by-waypoint
projection (``waypoint``) and the whole-path QP (``path``, :mod:`vsplan.planning.path_qp`).

    python scripts/bench_planner.py [--n 100] [--seed 1] [--robot free] [--smoothing 0.05]
                                    [--rotation geodesic|adapt]

Per method: how many scenarios plan, the planned path's length over the straight line's, the
largest turn between consecutive segments [deg], the least margin along the path (dense) [px],
and the planning time [ms] (all uncertainty rounds), as medians with the worst; then the
scenarios one of the methods did not plan. The closed-loop figures (peak acceleration, success)
come from ``vsplan bench --random N --seed S --controllers planned --sweep planner.method=waypoint,path``.
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np

from vsplan.errors import VsplanError
from vsplan.generate import ROBOT_FAMILIES, random_scenario
from vsplan.machine import describe_machine
from vsplan.planning.result import summary
from vsplan.planning.uncertainty import plan_scenario
from vsplan.scenario import scenario_from_dict
from vsplan_cli.script import positive_int, run_script

METHODS = ("waypoint", "path")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=positive_int, default=100)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--robot", default="free", choices=ROBOT_FAMILIES)
    parser.add_argument("--smoothing", type=float, default=0.05)
    parser.add_argument("--rotation", default="geodesic", choices=("geodesic", "adapt"))
    args = parser.parse_args()
    print(f"machine: {describe_machine()}")
    rows: dict[str, list[dict]] = {m: [] for m in METHODS}
    failed: dict[str, list[str]] = {m: [] for m in METHODS}
    for index in range(args.n):
        data = random_scenario(args.seed, index, args.robot)
        scenario = scenario_from_dict(data, name=data["name"], source=data["name"])
        for method in METHODS:
            try:
                chosen = replace(
                    scenario, planner_method=method, smoothing=args.smoothing, planner_rotation=args.rotation
                )
                f = summary(plan_scenario(chosen))
            except VsplanError as e:
                failed[method].append(f"{scenario.name}: {type(e).__name__}: {e}")
                continue
            length = f["path_length_m"]
            rows[method].append(
                {
                    "ratio": length["planned"] / length["straight"] if length["straight"] > 1e-3 else np.nan,
                    "turn": f["max_turn_deg"]["planned"],
                    "margin": f["min_margin_px"]["planned"],
                    "ms": f["plan_time_ms"],
                }
            )
    print(
        f"{args.n} random scenarios (seed {args.seed}, {args.robot}), smoothing {args.smoothing}, "
        f"rotation {args.rotation}"
    )
    heads = ("path ratio", "largest turn", "min margin", "plan [ms]")
    print(f"{'method':>9} {'planned':>8} " + " ".join(f"{h:>18}" for h in heads))
    print(f"{'':>9} {'':>8} " + " ".join(f"{h:>18}" for h in ("median / worst",) * 3 + ("median / max",)))
    for method in METHODS:
        r = rows[method]
        col = {k: np.array([x[k] for x in r]) for k in ("ratio", "turn", "margin", "ms")}
        ratio = col["ratio"][np.isfinite(col["ratio"])]
        print(
            f"{method:>9} {len(r):>4}/{args.n:<3} {np.median(ratio):>8.4f} / {ratio.max():<6.4f} "
            f"{np.median(col['turn']):>8.2f} / {col['turn'].max():<7.2f} "
            f"{np.median(col['margin']):>7.2f} / {col['margin'].min():<6.2f} "
            f"{np.median(col['ms']):>7.1f} / {col['ms'].max():<7.1f}"
        )
    for method in METHODS:
        for line in failed[method]:
            print(f"  {method} did not plan {line}")


if __name__ == "__main__":
    run_script(main)
