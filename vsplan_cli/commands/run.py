"""``vsplan run``: one closed-loop episode, with ``--video`` and ``--log``; exit 1 unless it
converged."""

from __future__ import annotations

import argparse
import sys

from vsplan.errors import check_choice
from vsplan.io import check_output_path
from vsplan.planning.separation import SEPARATION_TOL_PX
from vsplan.planning.uncertainty import SETTLED_PX
from vsplan.scenario import SENSOR_TYPES
from vsplan_cli import EXIT_ERROR, EXIT_OK
from vsplan_cli.commands.common import (
    JSON_SUFFIXES,
    LOG_FORMAT,
    fmt_angle,
    fmt_length,
    fmt_px,
    load_scenario,
    report,
)

__all__ = ["main"]


def main(args: argparse.Namespace) -> int:
    from vsplan_sim.episode import CONTROLLERS, summary  # the simulator loads MuJoCo: only for `run`
    from vsplan_sim.video_writer import VIDEO_FORMAT, VIDEO_SUFFIXES

    video = check_output_path(args.video, "--video", VIDEO_SUFFIXES, VIDEO_FORMAT) if args.video else None
    log = check_output_path(args.log, "--log", JSON_SUFFIXES, LOG_FORMAT) if args.log else None
    from vsplan_sim.progress import EpisodeProgress
    from vsplan_sim.record import record_episode

    check_choice("--controller", args.controller, CONTROLLERS)
    if args.sensor:
        check_choice("--sensor", args.sensor, SENSOR_TYPES)
    scenario = load_scenario(args.scenario)
    progress = EpisodeProgress() if sys.stderr.isatty() and not args.json else None
    try:
        result = record_episode(
            scenario, args.controller, sensor=args.sensor, video=video, log=log, progress=progress
        )
    finally:
        if progress is not None:
            progress.clear()
    figures = summary(result) | {"video": str(video) if video else None, "log": str(log) if log else None}
    report(args, figures, _print_run_summary)
    return EXIT_OK if result.converged else EXIT_ERROR


def _print_run_summary(f: dict) -> None:
    m = f["min_margin_px"]
    simulated = f["steps"] * f["dt_s"]
    print(f"scenario {f['scenario']}, controller {f['controller']}: {f['status']} after {f['steps']} steps")
    per_step = "" if f["ms_per_step"] is None else f", {f['ms_per_step']:.2f} ms per step"
    print(f"  {simulated:.2f} s simulated, {f['wall_time_s']:.2f} s wall{per_step}")
    print(f"  {f['message']}")
    error = f["final_feature_error_px"]
    error = "-" if error is None else f"{error:.3f} px"
    print(
        f"  final error {error}, {fmt_length(f['final_position_error_m'])}, "
        f"{fmt_angle(f['final_rotation_error_rad'])}"
    )
    detected, true = fmt_px(m["detected"]), fmt_px(m["true"])
    print(f"  min margin  detected {detected}   true {true}   (margin {f['margin_px']:g} px)")
    path, straight = f["path_length_m"], f["straight_line_length_m"]
    print(f"  camera path {fmt_length(path)}   straight line {fmt_length(straight)}")
    if f["saturated_steps"]:
        print(f"  the speed limits scaled the twist down in {f['saturated_steps']} of {f['steps']} steps")
    excess = f["uncertainty_excess_px"]
    if excess is not None and excess > SETTLED_PX:
        print(
            f"  the plan's margins did not settle: its own call for up to {excess:.2f} px more than it keeps"
        )
    short = f["plan_separation_short_px"]
    if short is not None and short > SEPARATION_TOL_PX:
        print(
            f"  the plan brings two markers' images {short:.2f} px closer than separation_px "
            f"({f['plan_min_separation_px']:.2f} px apart): the detector may merge them"
        )
    r = f["replans"]
    if r is not None:
        times = "" if not r["count"] else f", median {r['median_ms']:.1f} ms, max {r['max_ms']:.1f} ms"
        print(f"  replans {r['count']} ({r['failed']} failed, {r['unsettled']} unsettled){times}")
    push = f["push"]
    if push is not None and push["applied_at_s"] is not None:
        print(f"  pushed by {push['position_m']} m (camera frame) at {push['applied_at_s']:.2f} s")
    elif push is not None:
        print(f"  the push at {push['at_s']:g} s was not applied: the episode ended at {simulated:.2f} s")
    for key in ("video", "log"):
        if f[key]:
            print(f"  {key} written to {f[key]}")
