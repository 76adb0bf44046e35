"""Run one headless closed-loop episode and print its summary (the same as ``vsplan run``).

python scripts/run_episode.py [SCENARIO] [--controller planned|straight|ibvs] [--log LOG.json] [--json]
"""

import sys

from vsplan_cli.main import main

if __name__ == "__main__":
    args = sys.argv[1:] or ["paper"]
    sys.exit(main(["run", *args]))
