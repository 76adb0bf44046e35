"""``vsplan``: plan and run visual servoing episodes from the command line.

Every error about the input prints one line on stderr and exits with code 2 (no traceback).
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import tomllib
from collections.abc import Sequence
from pathlib import Path

from vsplan.errors import InputError, VsplanError, check_choice
from vsplan.generate import write_random_scenarios
from vsplan.io import check_output_path, jsonable, write_json
from vsplan.plan import plan_to_dict, summary
from vsplan.planner import plan
from vsplan.problem import PlanningProblem
from vsplan.scenario import SENSOR_TYPES, builtin_scenarios, load_scenario

__all__ = ["main"]


def _cmd_scenarios(args: argparse.Namespace) -> int:
    if args.random is None:
        for name, description in builtin_scenarios().items():
            print(f"{name:<16} {description}")
        return 0
    out = _output_dir(args.out or "scenarios", "--out")
    for path in write_random_scenarios(_count(args.random, "--random"), args.seed, out):
        print(path)
    return 0


def _count(value: int, option: str) -> int:
    if value < 1:
        raise InputError(option, value, "a number of scenarios >= 1")
    return value


def _output_dir(path: str, option: str) -> Path:
    """``path`` as a directory, created if its parent exists."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise InputError(option, path, "a directory, not a file")
    if not out.parent.is_dir():
        raise InputError(option, path, f"a directory in an existing directory ({out.parent} does not exist)")
    out.mkdir(exist_ok=True)
    return out


def _cmd_plan(args: argparse.Namespace) -> int:
    out = check_output_path(args.out, "--out") if args.out else None
    scenario = load_scenario(args.scenario)
    result = plan(PlanningProblem.from_scenario(scenario))
    figures = {"scenario": scenario.name, **summary(result)}
    if out is not None:
        write_json(out, {"scenario": scenario.name, **plan_to_dict(result)})
        figures["out"] = str(out)
    return _report(args, figures, _print_plan_summary)


def _report(args: argparse.Namespace, figures: dict, print_summary) -> int:
    """Print ``figures`` as one JSON object (``--json``) or as a human summary; exit code 0."""
    if args.json:
        print(json.dumps(jsonable(figures)))
    else:
        print_summary(figures)
    return 0


def _print_plan_summary(f: dict) -> None:
    m, length, us = f["min_margin_px"], f["path_length_m"], f["qp_solve_us"]
    print(
        f"scenario {f['scenario']}: {f['waypoints']} waypoints, {f['corrected']} corrected by the QP, "
        f"{f['inserted']} inserted by the dense check"
    )
    print(
        f"  min margin  straight {_num(m['straight'])} px   planned {_num(m['planned'])} px   "
        f"(margin {f['margin_px']:g} px, planning margin {f['planning_margin_px']:g} px)"
    )
    print(f"  path length straight {length['straight']:.3f} m   planned {length['planned']:.3f} m")
    if f["qp_solves"]:
        print(
            f"  {f['qp_solves']} QP solves, median {us['median']:.1f} us, max {us['max']:.1f} us; "
            f"plan {f['plan_time_ms']:.1f} ms"
        )
    if "out" in f:
        print(f"  plan written to {f['out']}")


def _num(x: float | None) -> str:
    return "-inf" if x is None else f"{x:.2f}"


def _cmd_run(args: argparse.Namespace) -> int:
    video = check_output_path(args.video, "--video") if args.video else None
    log = check_output_path(args.log, "--log") if args.log else None
    from sim.episode import CONTROLLERS, summary  # the simulator loads MuJoCo: only for `run`
    from sim.record import record_episode

    check_choice("--controller", args.controller, CONTROLLERS)
    if args.sensor:
        check_choice("--sensor", args.sensor, SENSOR_TYPES)
    scenario = load_scenario(args.scenario)
    result = record_episode(scenario, args.controller, sensor=args.sensor, video=video, log=log)
    figures = summary(result) | {"video": str(video) if video else None, "log": str(log) if log else None}
    return _report(args, figures, _print_run_summary)


def _print_run_summary(f: dict) -> None:
    m = f["min_margin_px"]
    simulated = f["steps"] * f["dt_s"]
    print(f"scenario {f['scenario']}, controller {f['controller']}: {f['status']} after {f['steps']} steps")
    print(f"  {simulated:.2f} s simulated, {f['wall_time_s']:.2f} s wall, {f['ms_per_step']:.2f} ms per step")
    print(f"  {f['message']}")
    error = f["final_feature_error_px"]
    error = "-" if error is None else f"{error:.3f}"
    mm, mrad = f["final_position_error_m"] * 1e3, f["final_rotation_error_rad"] * 1e3
    print(f"  final error {error} px, {mm:.2f} mm, {mrad:.2f} mrad")
    detected, true = _num(m["detected"]), _num(m["true"])
    print(f"  min margin  detected {detected} px   true {true} px   (margin {f['margin_px']:g} px)")
    print(f"  camera path {f['path_length_m']:.3f} m   straight line {f['straight_line_length_m']:.3f} m")
    for key in ("video", "log"):
        if f[key]:
            print(f"  {key} written to {f[key]}")


def _scenario_sources(specs: Sequence[str]) -> list[str]:
    """Built-in names and files as given; directories expanded to their scenario files."""
    out = []
    for spec in specs:
        path = Path(spec)
        if path.is_dir():
            files = sorted(p for p in path.iterdir() if p.suffix.lower() in (".toml", ".json"))
            if not files:
                raise InputError("SCENARIO", spec, "a directory with .toml or .json scenario files")
            out += [str(p) for p in files]
        else:
            out.append(spec)
    return out


def _cmd_bench(args: argparse.Namespace) -> int:
    from sim.bench import BenchSpec, run_benchmark, summary_markdown
    from sim.episode import CONTROLLERS

    if args.workers is not None and args.workers < 1:
        raise InputError("--workers", args.workers, "a number of worker processes >= 1")
    if args.resume:
        out = Path(args.resume)
        try:
            spec = BenchSpec.from_dict(json.loads((out / "bench.json").read_text()))
        except (OSError, ValueError, KeyError, TypeError):
            raise InputError("--resume", args.resume, "a benchmark directory (with its bench.json)") from None
    else:
        out = _output_dir(args.out, "--out")
        sources = _scenario_sources(args.scenarios)
        if args.random is not None:
            scenario_dir = _output_dir(str(out / "scenarios"), "--out")
            count = _count(args.random, "--random")
            sources += [str(p) for p in write_random_scenarios(count, args.seed, scenario_dir)]
        controllers = tuple(
            check_choice("--controllers", c.strip(), CONTROLLERS) for c in args.controllers.split(",")
        )
        sensor = check_choice("--sensor", args.sensor, SENSOR_TYPES)
        sweep = _sweep(args.sweep) if args.sweep else None
        spec = BenchSpec(tuple(sources or builtin_scenarios()), controllers, sensor, sweep)
    for source in spec.sources:  # every input is valid (at every level) before anything runs
        for values in spec.sweep[1] if spec.sweep else [None]:
            load_scenario(source, None if values is None else {spec.sweep[0]: values})
    summary = run_benchmark(spec, out, workers=args.workers, scheduler=args.scheduler)
    figure = _bench_figure(summary, out / "summary.png")

    def print_summary(f: dict) -> None:
        print(summary_markdown(f), end="")
        files = [
            out / "episodes.csv",
            out / "summary.json",
            out / "summary.md",
            *([figure] if figure else []),
        ]
        print("written: " + ", ".join(map(str, files)))

    return _report(args, summary, print_summary)


def _sweep(text: str) -> tuple[str, tuple]:
    """``sensor.noise_px=0,0.5,1`` -> ``("sensor.noise_px", (0, 0.5, 1))`` (values read as TOML)."""
    field, _, values = text.partition("=")
    try:
        parsed = tuple(tomllib.loads(f"v = {v.strip()}")["v"] for v in values.split(","))
    except tomllib.TOMLDecodeError:
        parsed = ()
    if not field or not values or not parsed:
        raise InputError("--sweep", text, "FIELD=V1,V2,... e.g. sensor.noise_px=0,0.5,1,2")
    return field.strip(), parsed


def _bench_figure(summary: dict, path: Path) -> Path | None:
    try:
        from vsplan.figures import bench_figure
    except ImportError:
        return None
    try:
        bench_figure(summary, path)
    except ImportError:  # matplotlib (extra "plots") not installed: no figure
        return None
    return path


def _cmd_figure(args: argparse.Namespace) -> int:
    from vsplan.figures import fig7

    out = check_output_path(args.out, "--out")
    scenario = load_scenario(args.scenario)
    fig7(plan(PlanningProblem.from_scenario(scenario)), out, title=f"{scenario.name}: {scenario.description}")
    print(f"figure written to {out}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="vsplan", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("scenarios", help="list the built-in scenarios, or write random ones")
    p.add_argument("--random", type=int, metavar="N", help="write N random scenarios instead")
    p.add_argument(
        "--seed", type=int, default=0, metavar="S", help="seed of the random scenarios (default 0)"
    )
    p.add_argument("--out", metavar="DIR", help="directory for the random scenarios (default ./scenarios)")
    p.set_defaults(func=_cmd_scenarios)
    p = sub.add_parser("plan", help="plan the camera path of a scenario")
    p.add_argument("scenario", metavar="SCENARIO", help="a built-in scenario name or a .toml/.json file")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--out", metavar="PLAN.json", help="write the plan (waypoints, camera, target) to a file")
    p.set_defaults(func=_cmd_plan)
    p = sub.add_parser("run", help="run a closed-loop episode in MuJoCo (rendered images, OpenCV detection)")
    p.add_argument("scenario", metavar="SCENARIO", help="a built-in scenario name or a .toml/.json file")
    p.add_argument("--controller", default="planned", help="planned (default), straight, ibvs or pbvs")
    p.add_argument(
        "--sensor", help="render (rendered image + OpenCV, the default) or projection (analytic + noise)"
    )
    p.add_argument("--video", metavar="OUT.mp4", help="write an MP4 video, one frame per control step")
    p.add_argument("--log", metavar="LOG.json", help="write the summary and every step to a JSON file")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=_cmd_run)
    p = sub.add_parser("bench", help="run controllers on scenarios in parallel and summarize")
    p.add_argument(
        "scenarios",
        nargs="*",
        metavar="SCENARIO|DIR",
        help="built-in names, files or directories (default: all built-ins)",
    )
    p.add_argument(
        "--random", type=int, metavar="N", help="also N random scenarios (written to OUT/scenarios)"
    )
    p.add_argument(
        "--seed", type=int, default=0, metavar="S", help="seed of the random scenarios (default 0)"
    )
    p.add_argument(
        "--controllers", default="planned,straight,ibvs,pbvs", help="comma-separated (default: all four)"
    )
    p.add_argument("--workers", type=int, help="local worker processes (default: the core count)")
    p.add_argument(
        "--scheduler", metavar="ADDRESS", help="run on the Dask cluster at tcp://HOST:PORT instead"
    )
    p.add_argument("--sensor", default="render", help="render (default) or projection")
    p.add_argument(
        "--out", default="bench_results", metavar="DIR", help="output directory (default ./bench_results)"
    )
    p.add_argument(
        "--sweep",
        metavar="FIELD=V1,V2",
        help="run every episode at each value, e.g. sensor.noise_px=0,0.5,1,2",
    )
    p.add_argument(
        "--resume", metavar="DIR", help="finish the benchmark in DIR: run only the episodes not done yet"
    )
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.set_defaults(func=_cmd_bench)
    p = sub.add_parser(
        "figure", help="the paper's Fig. 7 for a scenario: camera paths and image trajectories"
    )
    p.add_argument("scenario", metavar="SCENARIO", help="a built-in scenario name or a .toml/.json file")
    p.add_argument("--out", required=True, metavar="FIG.png", help="the PNG file to write")
    p.set_defaults(func=_cmd_figure)
    return parser


def _terminate(signum: int, frame: object) -> None:
    raise KeyboardInterrupt  # SIGTERM: stop as for Ctrl-C, writing what is complete


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    signal.signal(signal.SIGTERM, _terminate)
    try:
        return args.func(args)
    except VsplanError as e:
        print(f"vsplan: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("vsplan: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
