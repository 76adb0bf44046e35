"""The controllers by name, registered through entry points: what each needs from the episode,
and how it is built.

A controller describes itself with a :class:`ControllerSpec` and registers it under the entry
point group ``vsplan.controllers`` (the name is the controller's, as ``--controller`` takes it).
The built-ins register the same way, in vsplan's own ``pyproject.toml``; a third party's package
adds one line to its own (``examples/plugin_controller/``)::

    [project.entry-points."vsplan.controllers"]
    adaptive_ibvs = "vsplan_adaptive_gain:SPEC"

A controller with ``settings`` (a frozen dataclass whose every field has a default) reads them
from the scenario table named after it; it gets them as ``ControlSetup.settings``.
"""

from __future__ import annotations

import functools
from importlib.metadata import EntryPoint
from typing import Any

from vsplan.controllers.base import Controller, ControllerSpec, ControlSetup
from vsplan.errors import DependencyError, check_choice
from vsplan.plugins import CONTROLLER_GROUP, is_builtin, names_of, registered
from vsplan.settings.records import TABLE_KEYS, Scenario
from vsplan.settings.tables import load_spec

__all__ = [
    "CONTROLLER_GROUP",
    "ControllerSpec",
    "controller_names",
    "controller_settings",
    "controller_spec",
    "controllers",
    "make_controller",
    "plugin_settings",
]


def controller_names() -> tuple[str, ...]:
    """The registered controllers' names, without importing any of them."""
    return names_of(CONTROLLER_GROUP)


def _load(ep: EntryPoint) -> ControllerSpec:
    return load_spec(ep, "controller", ControllerSpec)


@functools.cache
def controllers() -> dict[str, ControllerSpec]:
    """Every registered controller by name (each loaded once)."""
    out: dict[str, ControllerSpec] = {}
    for ep in registered(CONTROLLER_GROUP):
        if ep.name in out:
            raise DependencyError(f"two controllers are registered as {ep.name!r} ({CONTROLLER_GROUP})")
        out[ep.name] = _load(ep)
    return out


@functools.cache
def plugin_settings() -> dict[str, type]:
    """The settings dataclasses of the plug-in controllers that have them, by table name: only
    plug-ins are loaded (the built-ins' tables are the scenario's own)."""
    out = {}
    for ep in registered(CONTROLLER_GROUP):
        if not is_builtin(ep):
            spec = _load(ep)
            if spec.settings is not None:
                out[ep.name] = spec.settings
    return out


def controller_settings(name: str, scenario: Scenario) -> Any:
    """The settings ``name`` is given (:attr:`ControlSetup.settings`): its table in ``scenario``,
    or its settings' defaults where the scenario has none; ``None`` for a controller without."""
    spec = controller_spec(name)
    if spec.settings is None:
        return None
    if name in TABLE_KEYS:  # a built-in's table is the scenario's own ([cbf], [vpc])
        return getattr(scenario, name)
    return scenario.controller_settings.get(name) or spec.settings()


def controller_spec(name: str, field: str = "--controller") -> ControllerSpec:
    """The controller ``name``; :class:`~vsplan.errors.InputError` naming ``field`` otherwise."""
    specs = controllers()
    return specs[check_choice(field, name, tuple(specs))]


def make_controller(name: str, setup: ControlSetup) -> Controller:
    """A new controller ``name`` for an episode of ``setup``."""
    return controller_spec(name).make(setup)


def __getattr__(name: str) -> object:
    """``CONTROLLERS``: :func:`controllers`, loaded on first use."""
    if name == "CONTROLLERS":
        return controllers()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
