"""What the commands share: loading a scenario (views given as images taught by the simulator),
refusing options that would have no effect, and printing figures as JSON or as a summary."""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable

from vsplan.errors import InputError, check_choice
from vsplan.generate import ROBOT_FAMILIES
from vsplan.io import jsonable
from vsplan.scenario import Scenario, TaughtImage
from vsplan.scenario import load_scenario as _load_scenario

__all__ = [
    "JSON_SUFFIXES",
    "LOG_FORMAT",
    "fmt_angle",
    "fmt_length",
    "fmt_px",
    "load_scenario",
    "refuse_given",
    "report",
    "robot_family",
    "scenario_count",
]

#: Plans and run logs are JSON; ``vsplan figure`` tells a log from a scenario by its suffix.
JSON_SUFFIXES = (".json",)
LOG_FORMAT = "the log is JSON, which vsplan figure reads from .json files"


def _teach(view: TaughtImage):
    """The simulator's teacher of views given as images, loaded only when one is."""
    from vsplan_sim.teach import pose_from_image

    return pose_from_image(view)


def load_scenario(spec: str, overrides: dict | None = None) -> Scenario:
    """:func:`vsplan.scenario.load_scenario`, with views given as images taught (:mod:`vsplan_sim.teach`)."""
    return _load_scenario(spec, overrides, teach=_teach)


def refuse_given(args: argparse.Namespace, options: tuple[str, ...], expected: str) -> None:
    """:class:`InputError` for the first of ``options`` (``"--seed"``, ``"SCENARIO"``: the
    positional scenarios) given on the command line, where it would have no effect."""
    for option in options:
        value = getattr(args, "scenarios" if option == "SCENARIO" else option[2:].replace("-", "_"))
        if value is not None and value != []:
            raise InputError(option, " ".join(value) if isinstance(value, list) else value, expected)


def robot_family(value: str) -> str:
    return check_choice("--robot", value, ROBOT_FAMILIES)


def scenario_count(value: int, option: str) -> int:
    if value < 1:
        raise InputError(option, value, "a number of scenarios >= 1")
    return value


def report(args: argparse.Namespace, figures: dict, print_summary: Callable[[dict], None]) -> None:
    """Print ``figures`` as one JSON object (``--json``) or as a human summary."""
    if args.json:
        print(json.dumps(jsonable(figures)))
    else:
        print_summary(figures)


def fmt_px(x: float | None) -> str:
    return "-" if x is None else ("-inf px" if x == float("-inf") else f"{x:.2f} px")


def fmt_length(m: float | None) -> str:
    """``1.80 mm`` below 10 cm, else ``0.412 m``."""
    if m is None:
        return "-"
    return f"{m * 1e3:.2f} mm" if m < 0.1 else f"{m:.3f} m"


def fmt_angle(rad: float | None) -> str:
    """``0.62 mrad`` below 0.1 rad, else ``2.001 rad (114.6 deg)``."""
    if rad is None:
        return "-"
    return f"{rad * 1e3:.2f} mrad" if rad < 0.1 else f"{rad:.3f} rad ({rad * 57.29577951308232:.1f} deg)"
