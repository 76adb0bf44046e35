"""Typed errors of vsplan.

Every error the library raises on purpose derives from :class:`VsplanError`, so a caller
(and the command line, which prints one line and exits with code 2) can catch them all.

- :class:`InputError`: a value is not what was expected (a scenario field, an argument).
  The message names the field, the value received and what was expected.
- :class:`InfeasibleError`: no camera position satisfies the constraints at a waypoint.
- :class:`SolverError`: the QP solver failed on a problem that is not infeasible.
- :class:`SensingError`: features could not be measured in an image (a marker not detected,
  pose estimation failed).
- :class:`OutputError`: an output file could not be written (disk full, permissions).
- :class:`DependencyError`: an installed package is not a version vsplan works with.
"""

from __future__ import annotations

import difflib
from typing import Any

__all__ = [
    "DependencyError",
    "InfeasibleError",
    "InputError",
    "OutputError",
    "SensingError",
    "SolverError",
    "VsplanError",
    "check_choice",
    "did_you_mean",
]


class VsplanError(Exception):
    """Base class of every error raised by vsplan."""


class InputError(VsplanError, ValueError):
    """A field has a value that is not what was expected.

    Attributes:
        field: dotted name of the field, e.g. ``"camera.fx"`` or ``"initial.look_at"``.
        value: the value received (``None`` when the field is missing).
        expected: what was expected, in words.
        source: the file (or built-in scenario) the value came from, if any.
    """

    def __init__(
        self,
        field: str,
        value: Any,
        expected: str,
        *,
        source: str | None = None,
        missing: bool = False,
    ) -> None:
        self.field = field
        self.value = value
        self.expected = expected
        self.source = source
        self.missing = missing
        super().__init__(self._message())

    def _message(self) -> str:
        where = f"{self.source}: " if self.source else ""
        if self.missing:
            return f"{where}{self.field} is missing: expected {self.expected}"
        return f"{where}{self.field} = {_short(self.value)}: expected {self.expected}"

    def with_source(self, source: str) -> InputError:
        """The same error, attributed to ``source`` (a file name) unless it already is."""
        if self.source is not None:
            return self
        return InputError(self.field, self.value, self.expected, source=source, missing=self.missing)


class InfeasibleError(VsplanError):
    """No camera position satisfies the constraints.

    Attributes:
        waypoint: index of the waypoint on the straight path (``None`` if not about a waypoint).
        groups: names of the constraint groups that cannot hold together, e.g.
            ``("visibility", "workspace")``.
    """

    def __init__(self, message: str, *, waypoint: int | None, groups: tuple[str, ...]) -> None:
        self.waypoint = waypoint
        self.groups = groups
        super().__init__(message)


class SolverError(VsplanError):
    """The QP solver did not return a verified solution of a feasible problem."""


class SensingError(VsplanError):
    """Features could not be measured: a marker not detected, or pose estimation failed."""


class OutputError(VsplanError):
    """An output file could not be written; ``path`` is the file, the message says why."""

    def __init__(self, path: str, reason: str) -> None:
        self.path, self.reason = path, reason
        super().__init__(f"could not write {path}: {reason}")


class DependencyError(VsplanError):
    """An installed package is not a version vsplan works with; the message says which is needed."""


def did_you_mean(value: object, choices: tuple[str, ...]) -> str:
    """`` (did you mean ibvs?)`` for the choice closest to a misspelled ``value``, else ``""``."""
    close = difflib.get_close_matches(str(value), choices, n=1, cutoff=0.6)
    return f" (did you mean {close[0]}?)" if close else ""


def check_choice(field: str, value: object, choices: tuple[str, ...]) -> str:
    """``value`` if it is one of ``choices``, else :class:`InputError` naming ``field`` (with
    the closest choice suggested)."""
    if value not in choices:
        raise InputError(field, value, f"one of {', '.join(choices)}{did_you_mean(value, choices)}")
    return value  # type: ignore[return-value]


def _short(value: Any, limit: int = 80) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."
