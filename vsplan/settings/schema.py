"""How the fields of a settings table describe themselves: a default, a unit, one line of doc
and the reader that checks a given value (:func:`setting`), so that one generic reader
(:func:`vsplan.settings.fields.read_settings`) builds the tables and the reference of the
scenario keys (:mod:`vsplan.settings.reference`) is generated from them.

A reader is called as ``read(table, key, default)`` for a key the table gives (a key not given
keeps its default) and returns the value or raises :class:`~vsplan.errors.InputError` naming
the field, the value and what was expected; ``table`` is a
:class:`vsplan.settings.fields.Table`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

from vsplan.errors import InputError, check_choice

__all__ = [
    "MAX_MAGNITUDE", "Reader", "choice", "count", "fraction", "how_many", "intrinsic_fractions", "is_bounded",
    "is_number", "nonnegative", "number_in", "positive", "positive_integer", "setting", "triple",
]  # fmt: skip

#: Numbers are refused above this magnitude (a typo's extra digits, an overflow).
MAX_MAGNITUDE = 1e6
Reader = Callable[[Any, str, Any], Any]


def is_number(x: Any) -> bool:
    """An int or a float, not a bool."""
    return isinstance(x, int | float) and not isinstance(x, bool)


def is_bounded(x: Any) -> bool:
    """A number, finite and of magnitude at most ``MAX_MAGNITUDE``."""
    return is_number(x) and math.isfinite(x) and abs(x) <= MAX_MAGNITUDE


def setting(
    default: Any, doc: str, *, unit: str | None = None, read: Reader | None = None, example: Any = None
) -> Any:
    """A dataclass field with its ``default``, one line of ``doc``, its ``unit``, the ``read``
    that checks a given value (``None``: read by the default's type) and, for a key unset by
    default (``None``), an ``example`` value (the starter scenario shows it commented out)."""
    metadata = {"doc": doc, "unit": unit, "read": read, "example": example}
    return dataclasses.field(default=default, metadata={k: v for k, v in metadata.items() if v is not None})


def positive(unit: str) -> Reader:
    """A number > 0 in ``unit``."""
    return number_in(lambda x: x > 0.0, f"a positive number [{unit}]")


def nonnegative(unit: str) -> Reader:
    """A number >= 0 in ``unit``."""
    return number_in(lambda x: x >= 0.0, f"a finite number >= 0 [{unit}]")


def number_in(check: Callable[[float], bool], expected: str) -> Reader:
    """A finite number for which ``check`` holds, described as ``expected`` in errors."""
    return lambda table, key, default: table.number(key, default, check=check, expected=expected)


def fraction() -> Reader:
    """A relative error in (-0.5, 0.5)."""
    return number_in(lambda x: -0.5 < x < 0.5, "a fraction in (-0.5, 0.5), e.g. 0.05")


def count() -> Reader:
    """An integer >= 0."""
    return lambda table, key, default: table.integer(key, expected="an integer >= 0", minimum=0)


def positive_integer() -> Reader:
    """An integer >= 1."""
    return lambda table, key, default: table.integer(key, expected="an integer >= 1")


def how_many(what: str) -> Reader:
    """An integer number of ``what`` >= 1."""
    return lambda table, key, default: table.integer(key, expected=f"an integer number of {what} >= 1")


def choice(options: tuple[str, ...] | Callable[[], tuple[str, ...]]) -> Reader:
    """One of ``options`` (or of what a function of no arguments returns, read when needed)."""

    def read(table: Any, key: str, default: Any) -> str:
        names = options() if callable(options) else options
        return check_choice(table.field(key), table.string(key, default or ""), names)

    return read


def triple() -> Reader:
    """A list of 3 finite numbers, as a tuple."""

    def read(table: Any, key: str, default: Any) -> tuple[float, float, float]:
        v = table.vector(key, 3)
        return (float(v[0]), float(v[1]), float(v[2]))

    return read


def intrinsic_fractions(names: tuple[str, ...]) -> Reader:
    """One relative error for every one of ``names`` (fx, fy, cx, cy), or a list of one each,
    each in (-0.5, 0.5)."""
    expected = f"a fraction in (-0.5, 0.5), e.g. 0.05, or a list of {len(names)} ({', '.join(names)})"

    def read(table: Any, key: str, default: Any) -> tuple[float, ...]:
        value = table.raw(key, expected, default)
        listed = isinstance(value, list | tuple)
        if listed and len(value) != len(names):
            raise InputError(table.field(key), value, expected)
        for k, e in enumerate(value if listed else [value]):
            if not is_number(e) or not math.isfinite(e) or not -0.5 < e < 0.5:
                raise InputError(f"{table.field(key)}[{k}]" if listed else table.field(key), e, expected)
        return tuple(float(e) for e in value) if listed else (float(value),) * len(names)

    return read
