"""The registered controllers' names, in the order they are listed and benchmarked, read from
the entry points without importing any controller (standard library only: the command line
reads them before the numerical libraries load)."""

from __future__ import annotations

from importlib.metadata import EntryPoint, entry_points

__all__ = ["BUILTIN_DIST", "BUILTIN_ORDER", "CONTROLLER_GROUP", "controller_entry_points", "controller_names"]

#: The entry point group of the controllers.
CONTROLLER_GROUP = "vsplan.controllers"
#: The distribution whose entry points are the built-in controllers.
BUILTIN_DIST = "vsplan"
#: The built-ins' order (setuptools writes entry points sorted by name); plug-ins follow by name.
BUILTIN_ORDER = ("planned", "straight", "ibvs", "pbvs", "cbf", "vpc")


def controller_entry_points() -> list[EntryPoint]:
    """The group's entry points: the built-ins in :data:`BUILTIN_ORDER`, then the others by name."""
    found = list(entry_points(group=CONTROLLER_GROUP))

    def rank(ep: EntryPoint) -> tuple[int, int, str]:
        builtin = ep.dist is not None and ep.dist.name == BUILTIN_DIST
        where = BUILTIN_ORDER.index(ep.name) if builtin and ep.name in BUILTIN_ORDER else len(BUILTIN_ORDER)
        return (0 if builtin else 1, where, ep.name)

    return sorted(found, key=rank)


def controller_names() -> tuple[str, ...]:
    """The registered controllers' names (each once), without importing any of them."""
    return tuple(dict.fromkeys(ep.name for ep in controller_entry_points()))
