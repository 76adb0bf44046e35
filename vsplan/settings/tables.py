"""Plug-ins' settings tables: loading a registered spec and checking that its settings dataclass
can be a scenario table named after it.

A controller or a constraint kind registered under its entry point group
(:mod:`vsplan.plugins`) with ``settings`` (a frozen dataclass, every field with a default) is
configured by the scenario's top-level table of its name, read by
:func:`vsplan.settings.fields.read_settings`. A plug-in that cannot be loaded, is not the spec
its group expects, or whose settings cannot be such a table is a one-line
:class:`~vsplan.errors.DependencyError` naming it.
"""

from __future__ import annotations

from dataclasses import is_dataclass
from importlib.metadata import EntryPoint
from typing import TypeVar

from vsplan.errors import DependencyError
from vsplan.plugins import is_builtin
from vsplan.settings.fields import setting_type_error
from vsplan.settings.records import TOP_LEVEL_KEYS

__all__ = ["load_spec"]

S = TypeVar("S")


def load_spec(ep: EntryPoint, what: str, expected: type[S]) -> S:
    """The spec ``ep`` names, a ``expected`` (``what``: "controller", "constraint kind", for the
    errors), its ``settings`` (if any) checked as a scenario table named ``ep.name``."""
    where = f"the {what} {ep.name!r} ({ep.value}, entry point of {ep.group})"
    try:
        spec = ep.load()
    except Exception as e:  # a broken plug-in: its own error, named
        raise DependencyError(f"{where} failed to load: {type(e).__name__}: {e}") from None
    if not isinstance(spec, expected):
        raise DependencyError(f"{where} is a {type(spec).__name__}, expected a vsplan {expected.__name__}")
    settings = getattr(spec, "settings", None)
    if settings is not None and not is_builtin(ep):  # (the built-ins' are read with the scenario's)
        why = "it is no dataclass" if not is_dataclass(settings) else setting_type_error(settings)
        if why:
            raise DependencyError(f"{where}: its settings cannot be a scenario table: {why}")
        if ep.name in TOP_LEVEL_KEYS:
            raise DependencyError(f"{where}: its settings table would be the scenario's own [{ep.name}]")
    return spec
