"""The commands of ``vsplan`` (the parser and the exit codes are in :mod:`vsplan_cli.main`).

Every output path is checked before any work starts (its directory exists, a file can be
created there, and its suffix is that of what is written: ``.json`` plans and logs, ``.mp4``
videos, ``.png`` snapshots, ``.png``, ``.pdf`` or ``.svg`` figures), so that an episode or a
benchmark never runs only to lose its results, or to write them under a name that misleads.
"""

from __future__ import annotations

import argparse
import json
import sys
import tomllib
from collections.abc import Callable, Sequence
from pathlib import Path

from vsplan.errors import DependencyError, InputError, VsplanError, check_choice
from vsplan.generate import ROBOT_FAMILIES, write_random_scenarios
from vsplan.io import atomic_write, check_output_dir, check_output_path, jsonable, write_json
from vsplan.planning.result import Plan, plan_to_dict, summary
from vsplan.planning.separation import SEPARATION_TOL_PX
from vsplan.planning.trajectory import SPEED_SHARE
from vsplan.planning.uncertainty import MAX_ROUNDS, SETTLED_PX, plan_scenario, planned_trajectory
from vsplan.scenario import SENSOR_TYPES, Scenario, TaughtImage, builtin_scenarios, builtin_text
from vsplan.scenario import load_scenario as _load_scenario
from vsplan.starter import starter_scenario
from vsplan_cli import EXIT_ERROR, EXIT_OK

__all__ = ["run"]

#: Plans and run logs are JSON; ``vsplan figure`` tells a log from a scenario by its suffix.
JSON_SUFFIXES = (".json",)
LOG_FORMAT = "the log is JSON, which vsplan figure reads from .json files"


def run(args: argparse.Namespace) -> int:
    """Run the command ``args.command``; its exit code."""
    return COMMANDS[args.command](args)


def load(command: str) -> VsplanError | None:
    """Import what ``command`` needs (the simulator, MuJoCo and OpenCV for ``run`` and
    ``bench``; matplotlib, when installed, for ``bench`` and ``figure``), so that the caller can
    do it with interrupts held; the error of a library that cannot load, to be reported once
    interrupts are handled again."""
    try:
        if command in ("run", "bench"):
            import vsplan_sim.bench
            import vsplan_sim.record
        if command == "snapshot":
            import vsplan_sim.snapshot  # noqa: F401
        if command in ("bench", "figure"):
            from vsplan.figures import require_matplotlib

            require_matplotlib()
    except DependencyError as e:
        return None if command == "bench" and "matplotlib" in str(e) else e  # bench goes on without it
    except VsplanError as e:
        return e
    return None


def _teach(view: TaughtImage):
    """The simulator's teacher of views given as images, loaded only when one is."""
    from vsplan_sim.teach import pose_from_image

    return pose_from_image(view)


def load_scenario(spec: str, overrides: dict | None = None) -> Scenario:
    """:func:`vsplan.scenario.load_scenario`, with views given as images taught (:mod:`vsplan_sim.teach`)."""
    return _load_scenario(spec, overrides, teach=_teach)


def _cmd_scenarios(args: argparse.Namespace) -> int:
    if args.show is not None:
        _refuse_given(args, ("--random", "--seed", "--robot", "--out"), "nothing with --show NAME")
        print(builtin_text(args.show, "--show", "a built-in scenario name"), end="")
        return EXIT_OK
    if args.random is None:
        _refuse_given(
            args, ("--seed", "--robot", "--out"), "only with --random N (without it the built-ins are listed)"
        )
        for name, description in builtin_scenarios().items():
            print(f"{name:<16} {description}")
        return EXIT_OK
    count = _count(args.random, "--random")
    robot = _robot(args.robot or "free")
    out = check_output_dir(args.out or "scenarios", "--out")
    for path in write_random_scenarios(count, args.seed or 0, out, robot):
        print(path)
    return EXIT_OK


def _cmd_new(args: argparse.Namespace) -> int:
    out = check_output_path(args.file, "FILE", (".toml",), "the scenario is written as TOML")
    if out.exists():
        raise InputError(
            "FILE", str(out), "a file that does not exist yet (vsplan new never overwrites: remove it first)"
        )
    text = starter_scenario(out.stem, args.robot or "free")
    atomic_write(out, lambda f: f.write(text.encode()))
    print(f"scenario written to {out}: try vsplan plan {out}, then vsplan run {out} --video {out.stem}.mp4")
    return EXIT_OK


def _refuse_given(args: argparse.Namespace, options: tuple[str, ...], expected: str) -> None:
    """:class:`InputError` for the first of ``options`` (``"--seed"``, ``"SCENARIO"``: the
    positional scenarios) given on the command line, where it would have no effect."""
    for option in options:
        value = getattr(args, "scenarios" if option == "SCENARIO" else option[2:].replace("-", "_"))
        if value is not None and value != []:
            raise InputError(option, " ".join(value) if isinstance(value, list) else value, expected)


def _robot(value: str) -> str:
    return check_choice("--robot", value, ROBOT_FAMILIES)


def _count(value: int, option: str) -> int:
    if value < 1:
        raise InputError(option, value, "a number of scenarios >= 1")
    return value


def _cmd_plan(args: argparse.Namespace) -> int:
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
    _report(args, figures, _print_plan_summary)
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


def _report(args: argparse.Namespace, figures: dict, print_summary: Callable[[dict], None]) -> None:
    """Print ``figures`` as one JSON object (``--json``) or as a human summary."""
    if args.json:
        print(json.dumps(jsonable(figures)))
    else:
        print_summary(figures)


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
        f"  min margin  straight {_px(m['straight'])}   planned {_px(m['planned'])}   "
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
    if "out" in f:
        print(f"  plan written to {f['out']}")


def _px(x: float | None) -> str:
    return "-" if x is None else ("-inf px" if x == float("-inf") else f"{x:.2f} px")


def _length(m: float | None) -> str:
    """``1.80 mm`` below 10 cm, else ``0.412 m``."""
    if m is None:
        return "-"
    return f"{m * 1e3:.2f} mm" if m < 0.1 else f"{m:.3f} m"


def _angle(rad: float | None) -> str:
    """``0.62 mrad`` below 0.1 rad, else ``2.001 rad (114.6 deg)``."""
    if rad is None:
        return "-"
    return f"{rad * 1e3:.2f} mrad" if rad < 0.1 else f"{rad:.3f} rad ({rad * 57.29577951308232:.1f} deg)"


def _cmd_run(args: argparse.Namespace) -> int:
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
    _report(args, figures, _print_run_summary)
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
        f"  final error {error}, {_length(f['final_position_error_m'])}, "
        f"{_angle(f['final_rotation_error_rad'])}"
    )
    detected, true = _px(m["detected"]), _px(m["true"])
    print(f"  min margin  detected {detected}   true {true}   (margin {f['margin_px']:g} px)")
    path, straight = f["path_length_m"], f["straight_line_length_m"]
    print(f"  camera path {_length(path)}   straight line {_length(straight)}")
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
    from vsplan_sim.bench import (
        BenchSpec,
        earlier_outputs,
        remove_outputs,
        run_benchmark,
        summary_markdown,
        sweep_levels,
    )
    from vsplan_sim.episode import CONTROLLERS

    if args.workers is not None and args.workers < 1:
        raise InputError("--workers", args.workers, "a number of worker processes >= 1")
    if args.resume:
        defining = (
            "SCENARIO",
            "--random",
            "--seed",
            "--robot",
            "--controllers",
            "--sensor",
            "--out",
            "--sweep",
            "--overwrite",
        )
        _refuse_given(args, defining, "nothing with --resume (it runs the benchmark its bench.json defines)")
        out = Path(args.resume)
        try:
            spec = BenchSpec.from_dict(json.loads((out / "bench.json").read_text()))
        except (OSError, ValueError, KeyError, TypeError):
            raise InputError("--resume", args.resume, "a benchmark directory (with its bench.json)") from None
        check_output_dir(out, "--resume")
    else:
        names = args.controllers or ",".join(CONTROLLERS)
        controllers = tuple(check_choice("--controllers", c.strip(), CONTROLLERS) for c in names.split(","))
        sensor = check_choice("--sensor", args.sensor or "render", SENSOR_TYPES)
        sweep = _sweeps(args.sweep or [])
        sources = _scenario_sources(args.scenarios)
        count = _count(args.random, "--random") if args.random is not None else 0
        if not count:
            _refuse_given(args, ("--seed", "--robot"), "only with --random N (it sets the random scenarios)")
        robot = _robot(args.robot or "free")
        out = check_output_dir(args.out or "bench_results", "--out")
        earlier = earlier_outputs(out)
        if earlier and not args.overwrite:
            raise InputError(
                "--out", str(out),
                f"a directory without an earlier benchmark (it holds {earlier[0]}): finish that one with "
                f"--resume {out}, or replace its results with --overwrite",
            )  # fmt: skip
        if args.overwrite:
            remove_outputs(out)
        if count:
            scenario_dir = check_output_dir(out / "scenarios", "--out")
            sources += [str(p) for p in write_random_scenarios(count, args.seed or 0, scenario_dir, robot)]
        spec = BenchSpec(tuple(sources or builtin_scenarios()), controllers, sensor, sweep)
    for source in spec.sources:  # every input is valid (at every level) before anything runs
        for _, overrides in sweep_levels(spec.sweep):
            load_scenario(source, dict(overrides) or None)
    if not args.scheduler_timeout > 0.0:
        raise InputError("--scheduler-timeout", args.scheduler_timeout, "a positive time [s]")
    if args.scheduler:
        print(f"vsplan: connecting to the Dask scheduler at {args.scheduler}", file=sys.stderr)
    summary = run_benchmark(
        spec, out, workers=args.workers, scheduler=args.scheduler, scheduler_timeout_s=args.scheduler_timeout
    )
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

    _report(args, summary, print_summary)
    errors = sum(c["errors"] for c in summary["controllers"].values())
    return EXIT_ERROR if errors else EXIT_OK


def _sweep_value(text: str) -> object:
    """A sweep value read as TOML (``0.5``, ``true``, ``"path"``), or else the bare word as a string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text if text.replace("_", "").isalnum() else None


def _split_values(text: str) -> list[str]:
    """``text`` split at its commas outside brackets and quotes: ``[0.1,0,0],[0.2,0,0]`` -> two."""
    parts, depth, quote, start = [], 0, "", 0
    for i, c in enumerate(text):
        if quote:
            quote = "" if c == quote else quote
        elif c in "\"'":
            quote = c
        elif c == "[":
            depth += 1
        elif c == "]":
            depth -= 1
        elif c == "," and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    return [*parts, text[start:]]


def _sweep(text: str) -> tuple[str, tuple]:
    """``sensor.noise_px=0,0.5,1`` -> ``("sensor.noise_px", (0, 0.5, 1))``; ``planner.method=waypoint,path``
    -> ``("planner.method", ("waypoint", "path"))``; ``servo.push_position_m=[0.1,0,0],[0.2,0,0]``
    -> two lists (values read as TOML, bare words as strings)."""
    field, _, values = text.partition("=")
    parsed = tuple(_sweep_value(v.strip()) for v in _split_values(values))
    if not field or not values or not parsed or any(v is None for v in parsed):
        raise InputError("--sweep", text, "FIELD=V1,V2,... e.g. sensor.noise_px=0,0.5,1,2")
    return field.strip(), parsed


def _sweeps(texts: list[str]) -> tuple[tuple[str, tuple], ...]:
    """The ``--sweep`` options, one field each (:func:`_sweep`); a field given twice is refused."""
    out = tuple(_sweep(t) for t in texts)
    fields = [f for f, _ in out]
    for k, f in enumerate(fields):
        if f in fields[:k]:
            raise InputError("--sweep", texts[k], f"each field swept once ({f} is given twice)")
    return out


def _bench_figure(summary: dict, path: Path) -> Path | None:
    """``summary.png``, or ``None`` with a one-line note when matplotlib is not installed."""
    from vsplan.figures import bench_figure

    try:
        bench_figure(summary, path)
    except DependencyError as e:
        print(f"vsplan: {path.name} skipped: {e}", file=sys.stderr)
        return None
    return path


def _cmd_figure(args: argparse.Namespace) -> int:
    from vsplan.figures import FIGURE_SUFFIXES, fig7, require_matplotlib, run_figure, run_labels

    out = check_output_path(args.out, "--out", FIGURE_SUFFIXES, "the figure's format follows it")
    require_matplotlib()
    found = [(spec, _log_in(spec)) for spec in args.inputs]
    logs = [log for _, log in found if log is not None]
    if logs:
        if len(logs) != len(found):
            scenario = next(spec for spec, log in found if log is None)
            raise InputError(
                "SCENARIO|LOG.json", scenario, "logs only (a scenario's Fig. 7 is a figure of its own)"
            )
        labels = run_labels(logs, [Path(spec).stem for spec, _ in found])
        scenarios = dict.fromkeys(str(log.get("scenario")) for log in logs)  # in order, once each
        run_figure(logs, out, title=f"{', '.join(scenarios)}: {', '.join(labels)}", labels=labels)
    else:
        if len(args.inputs) > 1:
            raise InputError("SCENARIO", " ".join(args.inputs), "one scenario (or several logs)")
        scenario = load_scenario(args.inputs[0])
        fig7(plan_scenario(scenario), out, title=f"{scenario.name}: {scenario.description}")
    print(f"figure written to {out}")
    return EXIT_OK


def _log_in(spec: str) -> dict | None:
    """The run log in ``spec`` (a JSON file holding a run's steps, ``vsplan run --log``), checked
    to hold what a run figure draws; ``None`` when ``spec`` is no log (a scenario)."""
    path = Path(spec)
    if path.suffix.lower() != ".json" or not path.is_file():
        return None
    try:
        log = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(log, dict) or "steps" not in log:
        return None
    missing = [key for key in ("camera", "uv_star", "margin_px", "target_points_world") if key not in log]
    if missing or not log["steps"]:
        what = f"no {missing[0]}" if missing else "no steps"
        raise InputError("LOG.json", spec, f"a log written by vsplan run --log ({what})")
    return log


def _cmd_snapshot(args: argparse.Namespace) -> int:
    from vsplan_sim.snapshot import PNG_FORMAT, PNG_SUFFIXES, VIEWS, render_view, write_png

    view = check_choice("--view", args.view, VIEWS)
    out = check_output_path(args.out, "--out", PNG_SUFFIXES, PNG_FORMAT)
    write_png(out, render_view(load_scenario(args.scenario), view))
    print(f"{view} image written to {out}")
    return EXIT_OK


COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {
    "scenarios": _cmd_scenarios,
    "new": _cmd_new,
    "plan": _cmd_plan,
    "run": _cmd_run,
    "bench": _cmd_bench,
    "snapshot": _cmd_snapshot,
    "figure": _cmd_figure,
}
