"""Reading the fields of a table: :class:`Table` names every field ``table.key`` in its errors,
refuses unknown keys (the closest known one suggested), and reads numbers, vectors, points,
strings and orientations with the checks every table shares.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vsplan.errors import InputError, did_you_mean
from vsplan.poses import Pose
from vsplan.rotations import exp_so3, from_quat_wxyz, from_rpy, look_at
from vsplan.settings.records import ORIENTATIONS, TABLE_KEYS
from vsplan.settings.schema import MAX_MAGNITUDE, is_bounded, is_number

__all__ = [
    "BOUNDED",
    "MAX_MAGNITUDE",
    "QUAT_NORM_TOL",
    "SETTING_TYPES",
    "Table",
    "as_triple",
    "is_bounded",
    "is_number",
    "read_count",
    "read_fraction",
    "read_nonnegative",
    "read_orientation",
    "read_pose",
    "read_positive",
    "read_settings",
    "setting_type_error",
]

Array = NDArray[np.float64]

QUAT_NORM_TOL = 1e-3


BOUNDED = "finite, of magnitude <= 1e6"


class Table:
    """Reads the keys of one table, naming each field ``prefix.key`` in errors.

    Every key must be one of ``known``: an unknown one (a misspelling) is reported at once,
    before any missing key, with the closest known key suggested."""

    def __init__(self, data: Any, prefix: str, known: tuple[str, ...]) -> None:
        if not isinstance(data, Mapping):
            raise InputError(prefix or "scenario", data, "a table")
        self.data, self.prefix = data, prefix
        for key in data:
            if key not in known:
                what = "table or key" if not prefix else "key"
                raise InputError(
                    self.field(key),
                    data[key],
                    f"a known {what}{did_you_mean(key, known)}: one of {', '.join(known)}",
                )

    def field(self, key: str) -> str:
        name = key if str(key).isidentifier() else repr(key)  # a key with spaces or newlines quoted
        return f"{self.prefix}.{name}" if self.prefix else name

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, expected: str, default: Any = ...) -> Any:
        if key not in self.data:
            if default is ...:
                raise InputError(self.field(key), None, expected, missing=True)
            return default
        return self.data[key]

    def number(
        self,
        key: str,
        default: Any = ...,
        *,
        check: Callable[[float], bool] | None = None,
        expected: str = "a finite number",
    ) -> float:
        value = self.raw(key, expected, default)
        if value is default and default is not ...:
            return value
        if not is_number(value) or not math.isfinite(value) or (check and not check(value)):
            raise InputError(self.field(key), value, expected)
        if not is_bounded(value):
            raise InputError(self.field(key), value, f"{expected} ({BOUNDED})")
        return float(value)

    def integer(self, key: str, *, expected: str, minimum: int = 1) -> int:
        value = self.raw(key, expected)
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if not isinstance(value, int) or isinstance(value, bool) or value < minimum:
            raise InputError(self.field(key), value, expected)
        return value

    def string(self, key: str, default: str) -> str:
        value = self.raw(key, "a string", default)
        if not isinstance(value, str):
            raise InputError(self.field(key), value, "a string")
        return value

    def vector(self, key: str, n: int, default: Any = ..., *, what: str = "numbers") -> Array:
        expected = f"a list of {n} finite {what}"
        value = self.raw(key, expected, default)
        if value is default and default is not ...:
            return value
        if (
            not isinstance(value, list | tuple)
            or len(value) != n
            or not all(is_number(x) and math.isfinite(x) for x in value)
        ):
            raise InputError(self.field(key), value, expected)
        if not all(is_bounded(x) for x in value):
            raise InputError(self.field(key), value, f"a list of {n} {what}, each {BOUNDED}")
        return np.array(value, dtype=float)

    def points(self, key: str) -> Array:
        expected = "a list of at least 4 points [x, y, z] of finite numbers [m]"
        value = self.raw(key, expected)
        if not isinstance(value, list | tuple) or len(value) < 4:
            raise InputError(self.field(key), value, expected)
        for k, p in enumerate(value):
            if not isinstance(p, list | tuple) or len(p) != 3 or not all(is_bounded(x) for x in p):
                raise InputError(
                    f"{self.field(key)}[{k}]", p, f"a point [x, y, z] of 3 numbers [m], each {BOUNDED}"
                )
        return np.array(value, dtype=float)

    def subtable(self, key: str, *, required: bool) -> Table | None:
        if key not in self.data:
            if required:
                raise InputError(self.field(key), None, "a table", missing=True)
            return None
        return Table(self.data[key], self.field(key), TABLE_KEYS[key])


def read_orientation(table: Table, position: Array, *, camera: bool, prefix: str = "") -> Array:
    """The orientation of a table's pose: exactly one of the forms (keys ``prefix + form``)."""
    forms = ORIENTATIONS if camera else ORIENTATIONS[:3]
    given = [f for f in forms if table.has(prefix + f)]
    if len(given) > 1:
        raise InputError(
            table.field(prefix + given[1]),
            table.data[prefix + given[1]],
            f"exactly one orientation form, but {' and '.join(prefix + g for g in given)} are both given",
        )
    if table.has("up") and given != ["look_at"]:
        raise InputError(table.field("up"), table.data["up"], "up only together with look_at")
    if not given:
        if camera:
            raise InputError(
                table.prefix,
                None,
                f"an orientation: exactly one of {', '.join(forms)}",
                missing=True,
            )
        return np.eye(3)
    form = given[0]
    if form == "rotvec":
        return exp_so3(table.vector(prefix + "rotvec", 3))
    if form == "rpy":
        return from_rpy(table.vector(prefix + "rpy", 3))
    if form == "quat_wxyz":
        key = prefix + "quat_wxyz"
        q = table.vector(key, 4)
        if abs(np.linalg.norm(q) - 1.0) > QUAT_NORM_TOL:
            raise InputError(
                table.field(key),
                q.tolist(),
                f"a unit quaternion [w, x, y, z] (norm 1 +- {QUAT_NORM_TOL}, got {np.linalg.norm(q):.6g})",
            )
        return from_quat_wxyz(q)
    target = table.vector("look_at", 3)
    up = table.vector("up", 3, np.array([0.0, 0.0, 1.0]))
    if np.linalg.norm(target - position) < 1e-9:
        raise InputError(table.field("look_at"), target.tolist(), "a point different from the position")
    try:
        return look_at(position, target, up)
    except ValueError:
        raise InputError(
            table.field("up"),
            up.tolist(),
            "a direction not parallel to the viewing direction look_at - position",
        ) from None


def read_pose(table: Table, *, camera: bool) -> Pose:
    position = table.vector("position", 3)
    return Pose(read_orientation(table, position, camera=camera), position)


def read_positive(table: Table, key: str, default: float, unit: str) -> float:
    return table.number(key, default, check=lambda x: x > 0.0, expected=f"a positive number [{unit}]")


def as_triple(v: Array | None) -> tuple[float, float, float] | None:
    return None if v is None else (float(v[0]), float(v[1]), float(v[2]))


def read_nonnegative(table: Table, key: str, unit: str, default: float = 0.0) -> float:
    return table.number(key, default, check=lambda x: x >= 0.0, expected=f"a finite number >= 0 [{unit}]")


def read_fraction(table: Table, key: str) -> float:
    return table.number(
        key, 0.0, check=lambda x: -0.5 < x < 0.5, expected="a fraction in (-0.5, 0.5), e.g. 0.05"
    )


def read_count(table: Table, key: str, default: int) -> int:
    if not table.has(key):
        return default
    return table.integer(key, expected="an integer >= 0", minimum=0)


#: The field types a plug-in's settings may have, by the type of the field's default.
SETTING_TYPES = (bool, int, float, str)


def setting_type_error(cls: type) -> str | None:
    """Why the dataclass ``cls`` cannot be read as a settings table, or ``None`` when it can:
    every field has a default of one of :data:`SETTING_TYPES`."""
    for f in dataclasses.fields(cls):
        if f.default is not dataclasses.MISSING and "read" in f.metadata:
            continue  # its own reader (vsplan.settings.schema)
        if f.default is dataclasses.MISSING or not isinstance(f.default, SETTING_TYPES):
            return f"its field {f.name} needs a default of type bool, int, float or str"
    return None


def read_settings(table: Table, cls: type) -> Any:
    """The settings dataclass ``cls`` from ``table``: every key a field of ``cls`` (an unknown one
    is an :class:`InputError` naming the closest), each read by the ``read`` of its metadata
    (:func:`vsplan.settings.schema.setting`) or else by its default's type (a number of magnitude
    <= 1e6 for a float, an integer, true or false, a string) and, where the field's metadata has
    them, checked by ``check`` (a predicate) and described by ``expected`` or ``unit`` in the
    error; a key not given keeps its default."""
    values = {}
    for f in dataclasses.fields(cls):
        if not table.has(f.name):
            continue
        meta, default = f.metadata, f.default
        unit = f" [{meta['unit']}]" if "unit" in meta else ""
        check = meta.get("check")
        if "read" in meta:  # its own reader: it checks the value (vsplan.settings.schema)
            value, check = meta["read"](table, f.name, default), None
        elif isinstance(default, bool):
            expected = meta.get("expected", "true or false")
            value = table.raw(f.name, expected)
            if not isinstance(value, bool):
                raise InputError(table.field(f.name), value, expected)
        elif isinstance(default, int):
            expected = meta.get("expected", f"an integer{unit}")
            value = table.integer(f.name, expected=expected, minimum=-int(MAX_MAGNITUDE))
        elif isinstance(default, float):
            expected = meta.get("expected", f"a finite number{unit}")
            value = table.number(f.name, default, check=check, expected=expected)
            check = None  # checked by number
        else:
            expected = meta.get("expected", "a string")
            value = table.string(f.name, default)
        if check is not None and not check(value):
            raise InputError(table.field(f.name), value, expected)
        values[f.name] = value
    return cls(**values)
