"""Convergence under pixel noise: the final pose error and the steps of episodes at several noise
levels, with the statistical convergence test (``vsplan_sim.metrics.convergence_threshold_px``).

    python scripts/bench_noise.py [SCENARIO] [--sigmas 0.5,1,2] [--seeds 5] [--sensor render]

Prints, per noise level: the convergence threshold, how many episodes converged, and the median
and worst final position error [mm], rotation error [mrad] and feature error [px] (the true
features, without noise, against the desired image's true features).
"""

from __future__ import annotations

import argparse

import numpy as np

from vsplan.controllers import CONTROLLERS
from vsplan.machine import describe_machine
from vsplan.scenario import SENSOR_TYPES, load_scenario
from vsplan_cli.script import float_list, positive_int, run_script
from vsplan_sim.episode import convergence_threshold_px, run_episode, summary


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", default="paper")
    parser.add_argument(
        "--sigmas", type=float_list, default="0.5,1,2", help="noise levels [px], comma-separated"
    )
    parser.add_argument(
        "--seeds", type=positive_int, default=5, help="episodes per level (sensor seeds 0..N-1)"
    )
    parser.add_argument("--sensor", default="render", choices=SENSOR_TYPES)
    parser.add_argument("--controller", default="planned", choices=tuple(CONTROLLERS))
    args = parser.parse_args()
    print(f"machine: {describe_machine()}")
    print(f"scenario {args.scenario}, controller {args.controller}, sensor {args.sensor}, {args.seeds} seeds")
    print(
        "sigma [px] | threshold [px] | converged | position error [mm] median / max | "
        "rotation error [mrad] median / max | true feature error [px] median / max | steps median"
    )
    for sigma in args.sigmas:
        rows = []
        for seed in range(args.seeds):
            scenario = load_scenario(args.scenario, {"sensor.noise_px": sigma, "sensor.seed": seed})
            result = run_episode(scenario, args.controller, sensor=args.sensor)
            s = summary(result)
            uv_goal, _ = scenario.camera.project(scenario.target_points_world, scenario.T_wc_desired)
            true_error = float(np.linalg.norm(result.steps[-1].uv_true - uv_goal, axis=1).max())
            position, rotation = s["final_position_error_m"], s["final_rotation_error_rad"]
            rows.append((s["converged"], 1e3 * position, 1e3 * rotation, true_error, s["steps"]))
        ok = np.array([r[0] for r in rows])
        pos, rot, feat, steps = (np.array([r[i] for r in rows]) for i in range(1, 5))
        print(
            f"{sigma:g} | {convergence_threshold_px(scenario):.2f} | {ok.sum()}/{len(rows)} | "
            f"{np.median(pos):.1f} / {pos.max():.1f} | {np.median(rot):.2f} / {rot.max():.2f} | "
            f"{np.median(feat):.2f} / {feat.max():.2f} | {np.median(steps):.0f}"
        )


if __name__ == "__main__":
    run_script(main)
