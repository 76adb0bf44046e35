"""vsplan: plan and run visual servoing episodes from the command line.

Exit codes (the same for every command):

- 0: done; for ``run``, the episode converged; for ``bench``, every episode ran (whatever its
  outcome);
- 1: ``run``: the episode ran but did not converge (feature lost, diverged, step budget spent,
  sensing failed); ``bench``: at least one episode raised an error (a row with status ``error``);
- 2: bad input (a scenario, an option, an output path that cannot be written, a missing extra):
  one line on stderr, ``vsplan: error: ...``, without a traceback;
- 130: interrupted (Ctrl-C or SIGTERM): one line, ``vsplan: interrupted``, and where what was
  complete is written (see ``vsplan run --help``);
- 141: the output's reader went away (``vsplan plan paper | head -2``): nothing more is printed.

This module imports only the standard library (and vsplan's registry of controller names, which
reads the entry points with it), and the numerical libraries are loaded with
SIGINT and SIGTERM held, so that an interrupt at any moment ends with that one line; the
commands live in :mod:`vsplan_cli.commands`, one module each.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
from collections.abc import Iterator, Sequence

from vsplan.plugins import CONTROLLER_GROUP, SENSOR_GROUP, names_of
from vsplan_cli import EXIT_INPUT, EXIT_INTERRUPTED, EXIT_PIPE, SCHEDULER_TIMEOUT_S

__all__ = ["build_parser", "main"]


def _version() -> str:
    """``vsplan 0.2.0 (mujoco 4.0.1, proxsuite 0.8.0, ...)``: the versions a bug report needs."""
    from importlib import metadata  # 30 ms: only for --version

    def of(package: str) -> str:
        try:
            return metadata.version(package)
        except metadata.PackageNotFoundError:
            return "not installed"

    deps = ("mujoco", "proxsuite", "opencv-python-headless", "numpy", "imageio")
    found = ", ".join(f"{d} {of(d)}" for d in deps)
    return f"vsplan {of('vsplan')} ({found}; Python {sys.version.split()[0]})"


class _Version(argparse.Action):
    """``--version``: print :func:`_version` as one line (argparse's own wraps it) and exit."""

    def __call__(self, parser: argparse.ArgumentParser, *args: object) -> None:
        print(_version())
        parser.exit()


#: The families of random scenarios, for the help of ``--robot`` (``scenarios`` and ``bench``).
ROBOT_FAMILIES_HELP = (
    "for the free camera (default), the free camera with varied image sizes, fx != fy, off-centre "
    "principal points and planar targets (varied), a camera on a rail (rail: 1 cm around the chord, "
    "[planner] rotation = adapt) or eye-in-hand on an arm (panda)"
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="vsplan",
        description=__doc__.splitlines()[0],
        epilog="exit codes: 0 done (run: converged), 1 run: not converged / bench: an episode "
        "raised an error, 2 bad input, 130 interrupted, 141 output pipe closed",
    )
    parser.add_argument(
        "--version", action=_Version, nargs=0, help="show the versions of vsplan and its dependencies"
    )
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("scenarios", help="list the built-in scenarios, or write random ones")
    p.add_argument("--random", type=int, metavar="N", help="write N random scenarios instead")
    p.add_argument("--seed", type=int, metavar="S", help="seed of the random scenarios (default 0)")
    p.add_argument("--out", metavar="DIR", help="directory for the random scenarios (default ./scenarios)")
    p.add_argument("--robot", metavar="MODEL", help=f"random scenarios {ROBOT_FAMILIES_HELP}")
    p.add_argument(
        "--show", metavar="NAME", help="print the file of the built-in scenario NAME, to start from"
    )
    p = sub.add_parser(
        "new",
        help="write a starter scenario file: every table and key, with its default and a line of doc",
        description="Write a commented scenario file that plans and runs as written: the required "
        "tables active, every optional key commented out with its default. Never overwrites a file.",
    )
    p.add_argument(
        "file", metavar="FILE.toml", help="the scenario file to write (its stem names the scenario)"
    )
    p.add_argument(
        "--robot", metavar="MODEL", help="free (the free-flying camera, default) or a built-in arm (panda)"
    )
    p = sub.add_parser("plan", help="plan the camera path of a scenario")
    p.add_argument("scenario", metavar="SCENARIO", help="a built-in scenario name or a .toml/.json file")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--out", metavar="PLAN.json", help="write the plan (waypoints, camera, target) to a file")
    p.add_argument(
        "--method",
        metavar="METHOD",
        help="waypoint (the paper: each waypoint projected on its own) or path (one smooth QP over the "
        "whole path); default: the scenario's [planner] method",
    )
    p.add_argument(
        "--rotation",
        metavar="ROTATION",
        help="geodesic (the paper: the straight path's rotation kept) or adapt (the camera turned "
        "toward the target where no position sees every feature); default: the scenario's "
        "[planner] rotation",
    )
    p = sub.add_parser(
        "run",
        help="run a closed-loop episode in MuJoCo (rendered images, OpenCV detection)",
        description="Run a closed-loop episode. Exit code 0 when it converged, 1 when it did not. "
        "Interrupted (Ctrl-C, SIGTERM), the log holds the steps done so far with complete = false "
        "and the unfinished video is removed. On a terminal a progress line is shown on stderr.",
    )
    p.add_argument("scenario", metavar="SCENARIO", help="a built-in scenario name or a .toml/.json file")
    p.add_argument(
        "--controller",
        default="planned",
        help=f"one of {', '.join(names_of(CONTROLLER_GROUP))} (default planned)",
    )
    p.add_argument(
        "--sensor",
        help=f"one of {', '.join(names_of(SENSOR_GROUP))} (default render: the rendered image and "
        "OpenCV; projection: the analytic projection plus noise)",
    )
    p.add_argument(
        "--video", metavar="OUT.mp4", help="write an MP4 video in real time (25 frames per second)"
    )
    p.add_argument("--log", metavar="LOG.json", help="write the summary and every step to a JSON file")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout (no progress line)")
    p = sub.add_parser("bench", help="run controllers on scenarios in parallel and summarize")
    p.add_argument(
        "scenarios", nargs="*", metavar="SCENARIO|DIR",
        help="built-in names, files or directories (default: all built-ins)",
    )  # fmt: skip
    p.add_argument(
        "--random", type=int, metavar="N", help="also N random scenarios (written to OUT/scenarios)"
    )
    p.add_argument("--seed", type=int, metavar="S", help="seed of the random scenarios (default 0)")
    p.add_argument("--robot", metavar="MODEL", help=f"the random scenarios {ROBOT_FAMILIES_HELP}")
    p.add_argument("--controllers", help="comma-separated (default: all)")
    p.add_argument("--workers", type=int, help="local worker processes (default: the core count)")
    p.add_argument(
        "--scheduler", metavar="ADDRESS", help="run on the Dask cluster at tcp://HOST:PORT instead"
    )
    p.add_argument(
        "--scheduler-timeout", type=float, default=SCHEDULER_TIMEOUT_S, metavar="S",
        help=f"how long to wait for the scheduler to answer (default {SCHEDULER_TIMEOUT_S:g} s)",
    )  # fmt: skip
    p.add_argument("--sensor", help=f"one of {', '.join(names_of(SENSOR_GROUP))} (default render)")
    p.add_argument(
        "--out", metavar="DIR", help="output directory (default ./bench_results); one holding an earlier "
        "benchmark is refused (see --resume, --overwrite)",
    )  # fmt: skip
    p.add_argument(
        "--overwrite", action="store_true", default=None,
        help="replace the results of an earlier benchmark in --out (they are removed before it starts)",
    )  # fmt: skip
    p.add_argument(
        "--sweep",
        action="append",
        metavar="FIELD=V1,V2",
        help="run every episode at each value, e.g. sensor.noise_px=0,0.5,1,2; given for several "
        "fields, at every combination of their values",
    )
    p.add_argument(
        "--resume",
        metavar="DIR",
        help="finish the benchmark in DIR: run only the episodes not done yet, as its bench.json defines "
        "them (scenarios, controllers, sensor and sweep are not given again)",
    )
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p = sub.add_parser("snapshot", help="write the camera image of a scenario's initial or desired view")
    p.add_argument("scenario", metavar="SCENARIO", help="a built-in scenario name or a .toml/.json file")
    p.add_argument("--view", required=True, help="initial or desired")
    p.add_argument("--out", required=True, metavar="IMAGE.png", help="the PNG file to write")
    p = sub.add_parser(
        "figure",
        help="the paper's Fig. 7 for a scenario, or the episodes of run logs (image plane, camera "
        "path, feature error, twist), overlaid",
    )
    p.add_argument(
        "inputs", nargs="+", metavar="SCENARIO|LOG.json",
        help="one scenario (built-in name or .toml/.json file), or logs written by vsplan run --log",
    )  # fmt: skip
    p.add_argument(
        "--out", required=True, metavar="FIG.png", help="the file to write: .png, .pdf or .svg (its format)"
    )
    return parser


def _terminate(signum: int, frame: object) -> None:
    raise KeyboardInterrupt  # SIGTERM: stop as for Ctrl-C, writing what is complete


@contextlib.contextmanager
def _signals_blocked() -> Iterator[None]:
    """Block SIGINT and SIGTERM while the numerical libraries load: a C extension interrupted
    in its initialization fails as an ``ImportError`` (pybind11: "initialization failed"), not
    as an interrupt. The signal stays pending and is handled at the end of the block. Threads
    that the libraries start meanwhile (OpenBLAS) inherit the mask, so signals reach the main
    thread."""
    held = {signal.SIGINT, signal.SIGTERM}
    signal.pthread_sigmask(signal.SIG_BLOCK, held)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, held)


def main(argv: Sequence[str] | None = None) -> int:
    signal.signal(signal.SIGTERM, _terminate)
    try:
        args = build_parser().parse_args(argv)
        with _signals_blocked():
            from vsplan.errors import VsplanError
            from vsplan_cli import commands

            loaded = commands.load(args.command)
        try:
            if loaded is not None:
                raise loaded
            return commands.run_command(args)
        except VsplanError as e:
            print(f"vsplan: error: {e}", file=sys.stderr)
            return EXIT_INPUT
    except KeyboardInterrupt as e:  # its notes say where what was complete went
        print("; ".join(["vsplan: interrupted", *getattr(e, "__notes__", ())]), file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # the reader went away (| head): end quietly, as Unix tools do
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # Python's last flush too
        return EXIT_PIPE


if __name__ == "__main__":
    sys.exit(main())
