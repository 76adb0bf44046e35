"""Record the video of an episode (default: ``paper`` with the ``planned`` controller).

    python scripts/record_video.py [SCENARIO] [OUT.mp4] [--controller planned|straight|ibvs]

The same as ``vsplan run SCENARIO --video OUT.mp4``.
"""

import argparse
import sys
from pathlib import Path

from vsplan_cli.main import main

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", default="paper")
    parser.add_argument("out", nargs="?", default=None, help="default: SCENARIO_CONTROLLER.mp4")
    parser.add_argument("--controller", default="planned")
    args = parser.parse_args()
    stem = Path(args.scenario).stem if Path(args.scenario).suffix in (".toml", ".json") else args.scenario
    out = args.out or f"{stem}_{args.controller}.mp4"
    sys.exit(main(["run", args.scenario, "--controller", args.controller, "--video", out]))
