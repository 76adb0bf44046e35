"""The registries' names: the entry point groups through which controllers, sensors and
constraint kinds register, and the names registered, read without importing any of them
(standard library only: the command line and the scenario reader list them before the
numerical libraries load).

A registered object is loaded by its registry: controllers by :mod:`vsplan.controllers.registry`,
sensors by :func:`vsplan_sim.sensors.make_sensor`, constraint kinds by
:mod:`vsplan.constraints.registry`.
"""

from __future__ import annotations

from importlib.metadata import EntryPoint, entry_points

__all__ = [
    "BUILTIN_DIST", "BUILTIN_ORDER", "CONSTRAINT_GROUP", "CONTROLLER_GROUP", "SENSOR_GROUP", "is_builtin",
    "names_of", "registered",
]  # fmt: skip

#: The entry point groups.
CONTROLLER_GROUP = "vsplan.controllers"
SENSOR_GROUP = "vsplan.sensors"
CONSTRAINT_GROUP = "vsplan.constraints"
#: The distribution whose entry points are the built-ins.
BUILTIN_DIST = "vsplan"
#: The built-ins' order in each group (setuptools writes entry points sorted by name); plug-ins
#: follow by name.
BUILTIN_ORDER: dict[str, tuple[str, ...]] = {
    CONTROLLER_GROUP: ("planned", "straight", "ibvs", "pbvs", "cbf", "vpc"),
    SENSOR_GROUP: ("render", "projection"),
    CONSTRAINT_GROUP: ("visibility", "depth", "workspace"),
}


def is_builtin(ep: EntryPoint) -> bool:
    return ep.dist is not None and ep.dist.name == BUILTIN_DIST


def registered(group: str) -> list[EntryPoint]:
    """The entry points of ``group``: the built-ins in :data:`BUILTIN_ORDER`, then the others by name."""
    order = BUILTIN_ORDER.get(group, ())

    def rank(ep: EntryPoint) -> tuple[int, int, str]:
        where = order.index(ep.name) if is_builtin(ep) and ep.name in order else len(order)
        return (0 if is_builtin(ep) else 1, where, ep.name)

    return sorted(entry_points(group=group), key=rank)


def names_of(group: str) -> tuple[str, ...]:
    """The names registered in ``group`` (each once), without importing any of them."""
    return tuple(dict.fromkeys(ep.name for ep in registered(group)))
