"""What the entry points in ``scripts/`` share with ``vsplan``: bad input is one line on stderr
and exit code 2, Ctrl-C one line and 130, never a traceback; argument types that say what they
expected.

    if __name__ == "__main__":
        run_script(main)
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import NoReturn

from vsplan.errors import VsplanError
from vsplan_cli import EXIT_INPUT, EXIT_INTERRUPTED, EXIT_OK

__all__ = ["choices_list", "float_list", "positive_int", "run_script"]


def run_script(main: Callable[[], int | None]) -> NoReturn:
    """Run a script's ``main`` and exit with its code (0 for ``None``); a
    :class:`~vsplan.errors.VsplanError` is ``SCRIPT: error: MESSAGE`` and exit code 2."""
    name = Path(sys.argv[0]).name
    try:
        code = main()
    except VsplanError as e:
        print(f"{name}: error: {e}", file=sys.stderr)
        sys.exit(EXIT_INPUT)
    except KeyboardInterrupt:
        print(f"{name}: interrupted", file=sys.stderr)
        sys.exit(EXIT_INTERRUPTED)
    sys.exit(EXIT_OK if code is None else code)


def positive_int(text: str) -> int:
    """An ``argparse`` type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: expected an integer >= 1")
    return value


def float_list(text: str) -> list[float]:
    """An ``argparse`` type: comma-separated finite numbers, ``0.5,1,2``."""
    try:
        values = [float(x) for x in text.split(",")]
    except ValueError:
        values = []
    if not values or not all(abs(v) < float("inf") for v in values):
        raise argparse.ArgumentTypeError(f"{text!r}: expected comma-separated numbers, e.g. 0.5,1,2")
    return values


def choices_list(choices: tuple[str, ...]) -> Callable[[str], list[str]]:
    """An ``argparse`` type: comma-separated names, each one of ``choices``."""

    def parse(text: str) -> list[str]:
        names = [x.strip() for x in text.split(",")]
        unknown = [x for x in names if x not in choices]
        if unknown:
            raise argparse.ArgumentTypeError(f"{unknown[0]!r}: expected one of {', '.join(choices)}")
        return names

    return parse
