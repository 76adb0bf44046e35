"""The commands of ``vsplan`` (the parser and the exit codes are in :mod:`vsplan_cli.main`).

Every output path is checked before any work starts (its directory exists, a file can be
created there, and its suffix is that of what is written: ``.json`` plans and logs, ``.mp4``
videos, ``.png`` snapshots, ``.png``, ``.pdf`` or ``.svg`` figures), so that an episode or a
benchmark never runs only to lose its results, or to write them under a name that misleads.

One module per command, each with ``main(args) -> int`` (its exit code); what they share is
:mod:`vsplan_cli.commands.common`.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

from vsplan.errors import DependencyError, VsplanError
from vsplan_cli.commands import bench, figure, new, plan, run, scenarios, snapshot

__all__ = ["COMMANDS", "load", "run_command"]


#: Each command's entry: ``main(args) -> int``, its exit code.
COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {
    "scenarios": scenarios.main,
    "new": new.main,
    "plan": plan.main,
    "run": run.main,
    "bench": bench.main,
    "snapshot": snapshot.main,
    "figure": figure.main,
}


def run_command(args: argparse.Namespace) -> int:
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
