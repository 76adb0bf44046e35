"""The constraint kinds by name, registered through the entry points ``vsplan.constraints``
(:mod:`vsplan.constraints.kinds`): the built-ins first (visibility, depth, workspace), then the
plug-ins by name. A third party's package adds one line to its ``pyproject.toml``::

    [project.entry-points."vsplan.constraints"]
    min_height = "my_package:KIND"
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from typing import Any

from vsplan.constraints.kinds import ConstraintSpec
from vsplan.errors import DependencyError
from vsplan.plugins import BUILTIN_ORDER, CONSTRAINT_GROUP, is_builtin, registered
from vsplan.settings.tables import load_spec

__all__ = ["active_kinds", "constraint_kinds", "constraint_settings"]


@functools.cache
def constraint_kinds() -> dict[str, tuple[ConstraintSpec, bool]]:
    """Every registered kind by name (each loaded once), and whether it is a built-in."""
    out: dict[str, tuple[ConstraintSpec, bool]] = {}
    for ep in registered(CONSTRAINT_GROUP):
        if ep.name in out:
            raise DependencyError(f"two constraint kinds are registered as {ep.name!r} ({CONSTRAINT_GROUP})")
        out[ep.name] = (load_spec(ep, "constraint kind", ConstraintSpec), is_builtin(ep))
    missing = [name for name in BUILTIN_ORDER[CONSTRAINT_GROUP] if not out.get(name, (None, False))[1]]
    if missing:  # a source tree never installed, or installed before the kinds were entry points
        raise DependencyError(
            f"vsplan's built-in constraint kinds {', '.join(missing)} are not registered under the "
            f"entry points {CONSTRAINT_GROUP}: install vsplan (python -m pip install -e .)"
        )
    return out


@functools.cache
def constraint_settings() -> dict[str, type]:
    """The settings dataclasses of the plug-in kinds that have them, by table name."""
    return {
        name: spec.settings
        for name, (spec, builtin) in constraint_kinds().items()
        if not builtin and spec.settings is not None
    }


def active_kinds(tables: Mapping[str, Any]) -> tuple[tuple[ConstraintSpec, Any], ...]:
    """The kinds of a problem whose scenario gave the plug-in tables ``tables`` (name ->
    settings), each with its settings: the built-ins and the plug-ins without settings always,
    a plug-in with settings where its table is given."""
    out = []
    for name, (spec, builtin) in constraint_kinds().items():
        if builtin or spec.settings is None:
            out.append((spec, None))
        elif name in tables:
            out.append((spec, tables[name]))
    return tuple(out)
