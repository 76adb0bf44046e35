"""``vsplan plan``: plan a scenario with the margins its uncertainties call for; its summary,
``--json``, ``--out`` the plan file."""

from __future__ import annotations

import argparse

from vsplan.io import check_output_path, write_json
from vsplan.planning.result import Plan, plan_to_dict, summary
from vsplan.planning.separation import SEPARATION_TOL_PX
from vsplan.planning.trajectory import SPEED_SHARE
from vsplan.planning.uncertainty import MAX_ROUNDS, SETTLED_PX, plan_scenario, planned_trajectory
from vsplan.scenario import Scenario
from vsplan_cli import EXIT_OK
from vsplan_cli.commands.common import (
    JSON_SUFFIXES,
    fmt_px,
    load_scenario,
    report,
)

__all__ = ["main"]


def main(args: argparse.Namespace) -> int:
    out = (
        check_output_path(args.out, "--out", JSON_SUFFIXES, "the plan is written as JSON")
        if args.out
        else None
    )
    chosen = {"planner.method": args.method, "planner.rotation": args.rotation}
    overrides = {k: v for k, v in chosen.items() if v is not None}
    scenario = load_scenario(args.scenario, overrides)
    result = plan_scenario(scenario)
    figures = {"scenario": scenario.name, **summary(result), **_trajectory_figures(result, scenario)}
    if out is not None:
        write_json(out, {"scenario": scenario.name, **plan_to_dict(result)})
        figures["out"] = str(out)
    report(args, figures, _print_plan_summary)
    return EXIT_OK


def _trajectory_figures(result: Plan, scenario: Scenario) -> dict:
    """How long the trajectory that ``planned`` tracks along the plan lasts, and its time law:
    ``quintic``, ``slowed quintic`` (where the centre would pass ``SPEED_SHARE`` of the speed
    limit, :func:`vsplan.planning.timing.slowed_quintic`) or ``limits``."""
    trajectory = planned_trajectory(result, scenario.servo)
    if scenario.servo.timing == "limits":
        law = "limits"
    else:
        law = "quintic" if trajectory.law is None else "slowed quintic"
    return {"trajectory_duration_s": trajectory.duration, "trajectory_law": law}


def _print_plan_summary(f: dict) -> None:
    m, length, us = f["min_margin_px"], f["path_length_m"], f["qp_solve_us"]
    print(
        f"scenario {f['scenario']}: {f['waypoints']} waypoints, {f['corrected']} corrected by the QP, "
        f"{f['inserted']} inserted by the dense check"
    )
    extra = f["uncertainty_margin_px"]
    for_uncertainty = ""
    if extra:
        for_uncertainty = f" + up to {extra['u']:.1f} / {extra['v']:.1f} px (u / v) for the uncertainties"
    print(
        f"  min margin  straight {fmt_px(m['straight'])}   planned {fmt_px(m['planned'])}   "
        f"(margin {f['margin_px']:g} px, planning margin {f['planning_margin_px']:g} px{for_uncertainty})"
    )
    print(
        f"  path length straight {length['straight']:.3f} m   planned {length['planned']:.3f} m   "
        f"(method {f['method']}; largest turn between segments {f['max_turn_deg']['planned']:.2f} deg)"
    )
    if f["min_joint_margin_rad"] is not None:
        how = (
            "planned in joint space (the camera's plan would press a joint limit)"
            if f["joint_space"]
            else "the camera's plan, realized by the joints"
        )
        print(
            f"  arm: {how}; every joint at least {f['min_joint_margin_rad']:.3f} rad inside its limits; "
            f"plan {f['plan_time_ms'] / 1e3:.2f} s"
        )
    if f["rotation"] == "adapt":
        print(f"  rotation adapt: the camera turned from the geodesic by up to {f['turned_deg']:.2f} deg")
    law = f["trajectory_law"]
    why = ""
    if law == "slowed quintic":
        why = f" (slowed where the camera centre would pass {SPEED_SHARE * 100:g} % of its speed limit)"
    elif law == "limits" and f["time_scale"] < 1.0:
        why = (
            f" at {f['time_scale'] * 100:g} % of the speed limits (at full speed the margins for the "
            "uncertainties had no solution)"
        )
    print(f"  trajectory {f['trajectory_duration_s']:.2f} s, time law {law}{why}")
    excess = f["uncertainty_excess_px"]
    if excess is not None and excess > SETTLED_PX:
        print(
            f"  the margins did not settle in {MAX_ROUNDS} plans with them: this plan's own call for up to "
            f"{excess:.2f} px more than it keeps"
        )
    gap, short, wanted = f["min_separation_px"], f["separation_short_px"], f["separation_px"]
    if gap is not None:
        kept = ""
        if short > SEPARATION_TOL_PX:
            kept = f"; no path keeps them apart: {short:.2f} px short"
        elif gap < wanted - SEPARATION_TOL_PX:
            kept = "; as close as an end view has them"
        print(f"  closest markers' images {gap:.2f} px apart (separation {wanted:g} px){kept}")
    if f["qp_solves"] and f["method"] == "path":
        n = f["qp_solves"]
        print(
            f"  {n} whole-path QP{'s' if n != 1 else ''}, median {us['median'] / 1e3:.1f} ms, "
            f"max {us['max'] / 1e3:.1f} ms; plan {f['plan_time_ms']:.1f} ms"
        )
    elif f["qp_solves"]:
        print(
            f"  {f['qp_solves']} QP solves, median {us['median']:.1f} us, max {us['max']:.1f} us (one solved "
            f"in a batch counts its share of the batch's time); plan {f['plan_time_ms']:.1f} ms"
        )
    if f["plans"] > 1:
        ms = f["stage_ms"]
        print(
            f"  {f['plans']} plans for the stated uncertainties' margins: planner {ms['plans']:.1f} ms, "
            f"tracking bounds {ms['bounds']:.1f} ms"
        )
    if "out" in f:
        print(f"  plan written to {f['out']}")
