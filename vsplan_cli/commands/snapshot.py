"""``vsplan snapshot``: a view of a scenario rendered to a PNG."""

from __future__ import annotations

import argparse

from vsplan.errors import check_choice
from vsplan.io import check_output_path
from vsplan_cli import EXIT_OK
from vsplan_cli.commands.common import (
    load_scenario,
)

__all__ = ["main"]


def main(args: argparse.Namespace) -> int:
    from vsplan_sim.snapshot import PNG_FORMAT, PNG_SUFFIXES, VIEWS, render_view, write_png

    view = check_choice("--view", args.view, VIEWS)
    out = check_output_path(args.out, "--out", PNG_SUFFIXES, PNG_FORMAT)
    write_png(out, render_view(load_scenario(args.scenario), view))
    print(f"{view} image written to {out}")
    return EXIT_OK
