"""``vsplan new FILE``: a starter scenario, never over an existing file."""

from __future__ import annotations

import argparse

from vsplan.errors import InputError
from vsplan.io import atomic_write, check_output_path
from vsplan.starter import starter_scenario
from vsplan_cli import EXIT_OK

__all__ = ["main"]


def main(args: argparse.Namespace) -> int:
    out = check_output_path(args.file, "FILE", (".toml",), "the scenario is written as TOML")
    if out.exists():
        raise InputError(
            "FILE", str(out), "a file that does not exist yet (vsplan new never overwrites: remove it first)"
        )
    text = starter_scenario(out.stem, args.robot or "free")
    atomic_write(out, lambda f: f.write(text.encode()))
    print(f"scenario written to {out}: try vsplan plan {out}, then vsplan run {out} --video {out.stem}.mp4")
    return EXIT_OK
