"""Output files: JSON-safe values and atomic writes (a temporary file, then a rename).

A file written here is either absent or complete: the content goes to a temporary file in the
same directory, which is flushed, synced and renamed over the target.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from vsplan.errors import InputError

__all__ = ["atomic_write", "check_output_path", "commit", "jsonable", "temporary_path", "write_json"]


def jsonable(value: Any) -> Any:
    """``value`` with numpy types turned into Python ones and non-finite floats into ``None``."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def check_output_path(path: str | Path, option: str) -> Path:
    """``path`` as a Path, if its directory exists; :class:`InputError` naming ``option`` if not."""
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(option, str(path), f"a file in an existing directory ({parent} does not exist)")
    if path.is_dir():
        raise InputError(option, str(path), "a file path, not a directory")
    return path


def temporary_path(path: str | Path, suffix: str = ".tmp") -> Path:
    """A new, empty temporary file next to ``path`` (hidden, ending in ``suffix``)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    os.close(fd)
    return Path(tmp)


def commit(tmp: Path, path: str | Path) -> None:
    """Give ``tmp`` the permissions of a newly created file (``mkstemp`` makes it 0600) and
    rename it to ``path``."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    os.replace(tmp, path)


def atomic_write(path: str | Path, write: Callable[[BinaryIO], None]) -> None:
    """Call ``write(f)`` on a temporary file next to ``path``, then rename it to ``path``."""
    tmp = temporary_path(path)
    try:
        with open(tmp, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        commit(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_json(path: str | Path, obj: Any) -> None:
    """Write ``obj`` as indented JSON, atomically."""
    data = (json.dumps(jsonable(obj), indent=1, allow_nan=False) + "\n").encode()
    atomic_write(path, lambda f: f.write(data))
