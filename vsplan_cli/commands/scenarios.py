"""``vsplan scenarios``: list the built-ins, print one (``--show``), or write random ones."""

from __future__ import annotations

import argparse

from vsplan.generate import write_random_scenarios
from vsplan.io import check_output_dir
from vsplan.scenario import builtin_scenarios, builtin_text
from vsplan_cli import EXIT_OK
from vsplan_cli.commands.common import (
    refuse_given,
    robot_family,
    scenario_count,
)

__all__ = ["main"]


def main(args: argparse.Namespace) -> int:
    if args.show is not None:
        refuse_given(args, ("--random", "--seed", "--robot", "--out"), "nothing with --show NAME")
        print(builtin_text(args.show, "--show", "a built-in scenario name"), end="")
        return EXIT_OK
    if args.random is None:
        refuse_given(
            args, ("--seed", "--robot", "--out"), "only with --random N (without it the built-ins are listed)"
        )
        for name, description in builtin_scenarios().items():
            print(f"{name:<16} {description}")
        return EXIT_OK
    count = scenario_count(args.random, "--random")
    robot = robot_family(args.robot or "free")
    out = check_output_dir(args.out or "scenarios", "--out")
    for path in write_random_scenarios(count, args.seed or 0, out, robot):
        print(path)
    return EXIT_OK
