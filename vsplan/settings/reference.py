"""The reference of the scenario keys, generated from the tables' fields (each field's default,
unit and line of doc, :func:`vsplan.settings.schema.setting`): the schema is written once, in
the records (:mod:`vsplan.settings.records`), and ``docs/reference/scenario.md`` is this module's
output (``python -m vsplan.settings.reference``; a test holds the file to it).
"""

from __future__ import annotations

import json
from dataclasses import fields
from typing import Any

from vsplan.settings.controllers import CBFSettings, VPCSettings
from vsplan.settings.records import FaultSettings, PlannerSettings, SensorSettings, ServoSettings

__all__ = ["DESCRIBED_TABLES", "scenario_reference", "table_reference"]

#: The tables whose fields describe themselves, with one line on each.
DESCRIBED_TABLES: tuple[tuple[str, type, str], ...] = (
    ("planner", PlannerSettings, "how the path is planned"),
    (
        "servo",
        ServoSettings,
        "the closed loop: gain, period, speed limits, time law",
    ),
    ("faults", FaultSettings, "what goes wrong in the loop, all off by default"),
    ("sensor", SensorSettings, "how the features are measured"),
    ("cbf", CBFSettings, "the barrier filter of the cbf controller"),
    ("vpc", VPCSettings, "the predictive controller vpc"),
)


def _value(value: Any) -> str:
    """A default as a scenario file writes it; ``None``: unset."""
    if value is None:
        return "unset"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, tuple | list):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    return json.dumps(value) if isinstance(value, str) else repr(value)


def table_reference(name: str, settings: type, about: str) -> str:
    """The Markdown section of the table ``[name]``: one row per key (default, unit, meaning)."""
    rows = [f"## `[{name}]`", "", f"{about[0].upper()}{about[1:]}.", "", "| key | default | unit | meaning |",
            "|---|---|---|---|"]  # fmt: skip
    for f in fields(settings):
        meta = f.metadata
        doc = meta["doc"].replace("|", "\\|")  # a choice's bars, not the table's
        rows.append(f"| `{f.name}` | `{_value(f.default)}` | {meta.get('unit', '')} | {doc} |")
    return "\n".join(rows) + "\n"


def scenario_reference() -> str:
    """The whole reference page (Markdown)."""
    head = (
        "# Scenario keys\n\n"
        "Generated from vsplan's settings records (`python -m vsplan.settings.reference`); every key is\n"
        "optional. A key that is unset by default takes effect only when given.\n"
    )
    return head + "".join("\n" + table_reference(*t) for t in DESCRIBED_TABLES)


if __name__ == "__main__":
    print(scenario_reference(), end="")
