"""The controllers of the closed loop, one per module, behind one interface
(:class:`~vsplan.controllers.base.Controller`: built from a
:class:`~vsplan.controllers.base.ControlSetup`, one ``velocity(ControlInput)`` per control
period), and their registry by name (:mod:`vsplan.controllers.registry`):

- ``planned``, ``straight``, ``ibvs``: :mod:`vsplan.controllers.ibvs`
- ``pbvs``: :mod:`vsplan.controllers.pbvs`
- ``cbf``: :mod:`vsplan.controllers.cbf` (IBVS with a field-of-view safety filter)
- ``vpc``: :mod:`vsplan.controllers.vpc` (visual predictive control)

A new controller is one module and one entry in ``CONTROLLERS``. The settings (``[cbf]``,
``[vpc]``) are in :mod:`vsplan.settings.controllers`, below the scenario reader and the
controllers; this package loads the controllers themselves only when they are asked for.
"""

from __future__ import annotations

from typing import Any

from vsplan.settings.controllers import CBFSettings, VPCSettings

__all__ = ["CONTROLLERS", "CBFSettings", "VPCSettings", "controller_spec", "make_controller"]


def __getattr__(name: str) -> Any:
    if name in ("CONTROLLERS", "controller_spec", "make_controller"):
        from vsplan.controllers import registry

        return getattr(registry, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
