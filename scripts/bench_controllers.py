"""Benchmark of the controllers' own computation per control step (the ``velocity`` call of
:mod:`vsplan.controllers`, without sensing, pose estimation or simulation): median, 99th
percentile and largest step [ms] of each controller over whole episodes, one process; and the
largest but for each episode's first period (``vpc`` starts cold there).

    python scripts/bench_controllers.py [SCENARIO ...] [--controllers ibvs,cbf,vpc]
                                        [--random 10 --seed 1] [--sensor projection]

The projection sensor (default here) gives the same control problems as rendered images up to
detection noise, at a fraction of the time; ``--sensor render`` measures the real loop.
"""

from __future__ import annotations

import argparse
import tempfile

import numpy as np

from sim.episode import run_episode
from vsplan.generate import write_random_scenarios
from vsplan.machine import describe_machine
from vsplan.scenario import load_scenario


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenarios", nargs="*", default=[])
    parser.add_argument("--controllers", default="ibvs,cbf,vpc")
    parser.add_argument("--random", type=int, default=10)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--sensor", default="projection")
    args = parser.parse_args()
    sources = list(args.scenarios)
    with tempfile.TemporaryDirectory() as tmp:
        if args.random:
            sources += [str(p) for p in write_random_scenarios(args.random, args.seed, tmp)]
        print(f"machine: {describe_machine()}")
        print(f"{len(sources)} scenarios, sensor {args.sensor}")
        columns = ("steps", "median", "p99", "max", "max>1st")
        print(f"{'controller':10s} " + " ".join(f"{c:>8s}" for c in columns) + "  [ms per step]  outcomes")
        for controller in args.controllers.split(","):
            ms, later, outcomes = [], [], {}
            for source in sources:
                result = run_episode(load_scenario(source), controller, sensor=args.sensor)
                ms += result.law_ms
                later += result.law_ms[1:]
                outcomes[result.status] = outcomes.get(result.status, 0) + 1
            a = np.array(ms)
            print(
                f"{controller:10s} {len(a):8d} {np.median(a):8.3f} {np.percentile(a, 99):8.3f} {a.max():8.3f}"
                f" {max(later):8.3f}"
                f"  {', '.join(f'{k} {v}' for k, v in sorted(outcomes.items()))}"
            )


if __name__ == "__main__":
    main()
