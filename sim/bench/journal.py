"""The benchmark journal ``episodes.jsonl``: one finished episode per line, appended at once.

Every line is flushed and synced when its episode finishes, so an interrupted or killed run
keeps every episode it finished, and ``vsplan bench --resume`` runs only the others.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from vsplan.io import deferred_interrupts, jsonable
from vsplan_sim.bench.tasks import row_key

__all__ = ["Journal"]


class Journal:
    """``episodes.jsonl`` in a benchmark directory (see the module docstring)."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def rows(self) -> list[dict]:
        """The rows written so far (a last line cut short by a crash is ignored), once each."""
        if not self.path.exists():
            return []
        rows: dict[tuple, dict] = {}
        for line in self.path.read_text().splitlines():
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue
            rows.setdefault(row_key(row), row)
        return list(rows.values())

    def append(self, row: dict) -> None:
        """Append ``row`` as one line, synced; an interrupt waits until the line is written (the
        file must never exist without the finished episode's line)."""
        line = (json.dumps(jsonable(row)) + "\n").encode()
        with deferred_interrupts(), open(self.path, "ab") as f:
            f.write(line)
            f.flush()
            os.fsync(f.fileno())
