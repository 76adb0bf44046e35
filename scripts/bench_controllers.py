"""Benchmark of the controllers' own computation per control step (the ``velocity`` call of
:mod:`vsplan.controllers`, without sensing, pose estimation or simulation): median, 99th
percentile and largest step [ms] of each controller over whole episodes, one process; the
largest but for each episode's first period (``vpc`` starts cold there); and, with
``--repeat R`` (default 3), the largest of each step's fastest of R identical runs.

    python scripts/bench_controllers.py [SCENARIO ...] [--controllers ibvs,cbf,vpc]
                                        [--random 10 --seed 1] [--sensor projection] [--repeat 3]

The projection sensor (default here) gives the same control problems as rendered images up to
detection noise, at a fraction of the time, and the same problems in every repeat (its noise is
seeded); ``--sensor render`` measures the real loop. A step's time in one run includes whatever
the machine's scheduler did meanwhile (on this 2-core machine ``ibvs``, whose work does not vary,
has single steps of 10 x its median); the fastest of R runs of the same step removes that and
keeps what the step itself costs, so "max of min" is the worst case of the computation.
"""

from __future__ import annotations

import argparse
import tempfile

import numpy as np

from vsplan.controllers import CONTROLLERS
from vsplan.generate import write_random_scenarios
from vsplan.machine import describe_machine
from vsplan.scenario import load_scenario
from vsplan_cli.script import choices_list, positive_int, run_script
from vsplan_sim.episode import run_episode

COLUMNS = ("steps", "median", "p99", "max", "max>1st", "max(min)")


def step_times(source: str, controller: str, sensor: str, repeat: int) -> tuple[np.ndarray, str]:
    """The control time [ms] of every step of one episode, (repeat, steps), and its status."""
    runs = [run_episode(load_scenario(source), controller, sensor=sensor) for _ in range(repeat)]
    if len({len(r.law_ms) for r in runs}) != 1:
        raise SystemExit(f"{source}: the repeats of {controller} differ in their steps")
    return np.array([r.law_ms for r in runs]), runs[0].status


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenarios", nargs="*", default=[])
    parser.add_argument("--controllers", type=choices_list(tuple(CONTROLLERS)), default="ibvs,cbf,vpc")
    parser.add_argument("--random", type=int, default=10)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--sensor", default="projection")
    parser.add_argument("--repeat", type=positive_int, default=3)
    args = parser.parse_args()
    sources = list(args.scenarios)
    with tempfile.TemporaryDirectory() as tmp:
        if args.random:
            sources += [str(p) for p in write_random_scenarios(args.random, args.seed, tmp)]
        print(f"machine: {describe_machine()}")
        print(f"{len(sources)} scenarios, sensor {args.sensor}, {args.repeat} runs of each")
        print(f"{'controller':10s} " + " ".join(f"{c:>8s}" for c in COLUMNS) + "  [ms per step]  outcomes")
        for controller in args.controllers:
            every, later, fastest, outcomes = [], [], [], {}
            for source in sources:
                ms, status = step_times(source, controller, args.sensor, args.repeat)
                every.append(ms.ravel())
                later.append(ms[:, 1:].ravel())
                fastest.append(ms.min(axis=0))
                outcomes[status] = outcomes.get(status, 0) + 1
            a, best = np.concatenate(every), np.concatenate(fastest)
            print(
                f"{controller:10s} {len(best):8d} {np.median(a):8.3f} {np.percentile(a, 99):8.3f}"
                f" {a.max():8.3f} {np.concatenate(later).max():8.3f} {best.max():8.3f}"
                f"  {', '.join(f'{k} {v}' for k, v in sorted(outcomes.items()))}"
            )


if __name__ == "__main__":
    run_script(main)
