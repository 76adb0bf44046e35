"""``vsplan bench``: controllers on scenarios (built-in, files, random), swept faults, resumable;
exit 1 when an episode raised."""

from __future__ import annotations

import argparse
import json
import sys
import tomllib
from collections.abc import Sequence
from pathlib import Path

from vsplan.errors import DependencyError, InputError, check_choice
from vsplan.generate import write_random_scenarios
from vsplan.io import check_output_dir
from vsplan.scenario import SENSOR_TYPES, builtin_scenarios
from vsplan_cli import EXIT_ERROR, EXIT_OK
from vsplan_cli.commands.common import (
    load_scenario,
    refuse_given,
    report,
    robot_family,
    scenario_count,
)

__all__ = ["main"]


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


def main(args: argparse.Namespace) -> int:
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
        refuse_given(args, defining, "nothing with --resume (it runs the benchmark its bench.json defines)")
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
        count = scenario_count(args.random, "--random") if args.random is not None else 0
        if not count:
            refuse_given(args, ("--seed", "--robot"), "only with --random N (it sets the random scenarios)")
        robot = robot_family(args.robot or "free")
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

    report(args, summary, print_summary)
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
    -> ``("planner.method", ("waypoint", "path"))``; ``faults.push_position_m=[0.1,0,0],[0.2,0,0]``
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
