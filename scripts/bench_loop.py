"""Benchmark of the closed loop against the rendering floor: milliseconds per control step,
split into render (with the read-back of the pixels), detection, pose estimation, control,
logging (with the video, when one is written) and simulation; beside it the floor, a bare MuJoCo
scene (a camera and four spheres, same image size, no multisampling, the same OpenGL backend;
:func:`vsplan_sim.render.floor_frame_ms`) measured in the same run, before every episode; and their ratio.

The floor is the fastest of three fresh contexts (the median frame of each): on this project's
machine a context's frames are either all about 1.05 ms or all about 1.6 ms (seen in one
process, one after the other), and the slow mode would flatter the ratio.

    python scripts/bench_loop.py [SCENARIO] [--controller planned] [--repeat 3] [--video]

``--video`` writes each episode's video (to a temporary directory) as ``vsplan run --video``.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from vsplan.controllers import CONTROLLERS
from vsplan.machine import describe_machine
from vsplan.scenario import load_scenario
from vsplan_cli.script import positive_int, run_script
from vsplan_sim.episode import TIMED
from vsplan_sim.record import record_episode
from vsplan_sim.render import floor_frame_ms


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", default="paper")
    parser.add_argument("--controller", default="planned", choices=tuple(CONTROLLERS))
    parser.add_argument("--repeat", type=positive_int, default=3)
    parser.add_argument("--video", action="store_true")
    args = parser.parse_args()
    scenario = load_scenario(args.scenario)
    cam = scenario.camera
    print(f"machine: {describe_machine()}")
    print(
        f"scenario {scenario.name}, controller {args.controller}, {cam.width}x{cam.height}, "
        f"video {'on' if args.video else 'off'}"
    )
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeat):
            floor = min(float(np.median(floor_frame_ms(cam.width, cam.height))) for _ in range(3))
            video = Path(tmp) / f"episode{k}.mp4" if args.video else None
            result = record_episode(scenario, args.controller, video=video)
            n = len(result.steps)
            split = [1e3 * result.timings_s[part] / n for part in TIMED]
            total = sum(split)
            rows.append([*split, total, floor, total / floor])
            print(
                f"  {n} steps, {result.status}: "
                + ", ".join(f"{part} {v:.2f}" for part, v in zip(TIMED, split, strict=True))
                + f" -> {total:.2f} ms/step; floor {floor:.2f} ms; ratio {total / floor:.2f}"
            )
    med = np.median(np.array(rows), axis=0)
    parts = ", ".join(f"{part} {v:.2f}" for part, v in zip(TIMED, med, strict=False))
    print(f"median: {parts}; total {med[-3]:.2f} ms/step; floor {med[-2]:.2f} ms; ratio {med[-1]:.2f}")


if __name__ == "__main__":
    run_script(main)
