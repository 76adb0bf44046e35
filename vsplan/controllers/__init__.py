"""The controllers of the closed loop, one per module, behind one interface
(:class:`~vsplan.controllers.base.Controller`: built from a
:class:`~vsplan.controllers.base.ControlSetup`, one ``velocity(ControlInput)`` per control
period), and their registry by name (:mod:`vsplan.controllers.registry`):

- ``planned``, ``straight``, ``ibvs``: :mod:`vsplan.controllers.ibvs`
- ``pbvs``: :mod:`vsplan.controllers.pbvs`
- ``cbf``: :mod:`vsplan.controllers.cbf` (IBVS with a field-of-view safety filter)
- ``vpc``: :mod:`vsplan.controllers.vpc` (visual predictive control)

Every controller registers a :class:`~vsplan.controllers.base.ControllerSpec` under the entry
points ``vsplan.controllers`` (the built-ins in vsplan's ``pyproject.toml``), so a new one, with
a settings table of its own, is one module and one entry point, in vsplan or in a package of
its own (``examples/plugin_controller/``). The settings of ``[cbf]`` and ``[vpc]`` are in
:mod:`vsplan.settings.controllers`. This package loads the controllers only when they are
asked for.
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "CONTROLLERS",
    "ControlInput",
    "ControlSetup",
    "Controller",
    "ControllerSpec",
    "controller_names",
    "controller_settings",
    "controller_spec",
    "make_controller",
    "plugin_settings",
]

_REGISTRY = (
    "CONTROLLERS",
    "controller_names",
    "controller_settings",
    "controller_spec",
    "make_controller",
    "plugin_settings",
)
_BASE = ("ControlInput", "ControlSetup", "Controller", "ControllerSpec")


def __getattr__(name: str) -> Any:
    if name in _REGISTRY:
        from vsplan.controllers import registry

        return getattr(registry, name)
    if name in _BASE:
        from vsplan.controllers import base

        return getattr(base, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
