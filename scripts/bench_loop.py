"""Benchmark of the closed loop: milliseconds per control step, split into render, detection,
control (pose estimation, desired features, control law) and simulation, and the real-time
factor (simulated time over wall time), over whole episodes without video.

    python scripts/bench_loop.py [SCENARIO] [--controller planned] [--repeat 3]
"""

from __future__ import annotations

import argparse

import numpy as np

from sim.episode import run_episode
from vsplan.machine import describe_machine
from vsplan.scenario import load_scenario


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", default="paper")
    parser.add_argument("--controller", default="planned")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    scenario = load_scenario(args.scenario)
    print(f"machine: {describe_machine()}")
    print(
        f"scenario {scenario.name}, controller {args.controller}, "
        f"{scenario.camera.width}x{scenario.camera.height}"
    )
    rows = []
    for _ in range(args.repeat):
        result = run_episode(scenario, args.controller)
        n = len(result.steps)
        split = {k: 1e3 * v / n for k, v in result.timings_s.items()}
        total = sum(split.values())
        rtf = n * scenario.servo.dt / result.wall_time_s
        rows.append([*split.values(), total, result.wall_time_s, rtf])
        print(
            f"  {n} steps, {result.status}: "
            + ", ".join(f"{k} {v:.2f}" for k, v in split.items())
            + f" -> {total:.2f} ms/step; episode {result.wall_time_s:.2f} s wall, real-time factor {rtf:.2f}"
        )
    med = np.median(np.array(rows), axis=0)
    print(
        f"median: render {med[0]:.2f} ms, detection {med[1]:.2f} ms, control {med[2]:.2f} ms, simulation "
        f"{med[3]:.2f} ms, total {med[4]:.2f} ms/step; real-time factor {med[6]:.2f} "
        f"(including setup: scene build, teaching images, plan)"
    )


if __name__ == "__main__":
    main()
