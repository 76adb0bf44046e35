"""Output files: JSON-safe values and atomic writes (a temporary file, then a rename).

A file written here is either absent or complete: the content goes to a temporary file in the
same directory, which is flushed, synced and renamed over the target. A write that fails (disk
full, permissions) raises :class:`~vsplan.errors.OutputError` naming the file.

Output paths are checked before any work starts (:func:`check_output_path`,
:func:`check_output_dir`): the directory must exist and a file must be creatable in it, which
is tried, not guessed from permission bits (root may "write" to ``/proc`` by its mode bits).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import tempfile
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from vsplan.errors import InputError, OutputError

__all__ = [
    "atomic_write",
    "check_output_dir",
    "check_output_path",
    "check_suffix",
    "commit",
    "deferred_interrupts",
    "jsonable",
    "temporary_path",
    "write_json",
]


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


def check_suffix(path: str | Path, option: str, suffixes: tuple[str, ...], written_as: str) -> Path:
    """``path`` as a Path if its suffix is one of ``suffixes`` (``".mp4"``, any case); else
    :class:`InputError` naming ``option``, saying what the file is ``written_as``."""
    path = Path(path)
    if path.suffix.lower() not in suffixes:
        names = suffixes[0] if len(suffixes) == 1 else f"{', '.join(suffixes[:-1])} or {suffixes[-1]}"
        raise InputError(option, str(path), f"a file ending in {names} ({written_as})")
    return path


def check_output_path(
    path: str | Path, option: str, suffixes: tuple[str, ...] = (), written_as: str = ""
) -> Path:
    """``path`` as a Path, if a file can be written there; :class:`InputError` naming ``option``
    if its directory does not exist, is not writable, or ``path`` is a directory, or (with
    ``suffixes``) if its suffix is not one of them (:func:`check_suffix`)."""
    path = check_suffix(path, option, suffixes, written_as) if suffixes else Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(option, str(path), f"a file in an existing directory ({parent} does not exist)")
    if path.is_dir():
        raise InputError(option, str(path), "a file path, not a directory")
    _probe(parent, option, str(path), "a file in a writable directory")
    return path


def check_output_dir(path: str | Path, option: str) -> Path:
    """``path`` as a writable directory, created if its parent exists; :class:`InputError`
    naming ``option`` if it cannot be."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise InputError(option, str(path), "a directory, not a file")
    if not out.parent.is_dir():
        raise InputError(
            option, str(path), f"a directory in an existing directory ({out.parent} does not exist)"
        )
    try:
        out.mkdir(exist_ok=True)
    except OSError as e:
        raise InputError(option, str(path), f"a directory that can be created ({_reason(e)})") from None
    _probe(out, option, str(path), "a writable directory")
    return out


def _probe(directory: Path, option: str, value: str, expected: str) -> None:
    """Create and remove a temporary file in ``directory``, or raise :class:`InputError`; an
    interrupt waits until the file is gone."""
    with deferred_interrupts():
        try:
            fd, tmp = tempfile.mkstemp(prefix=".vsplan-probe.", dir=directory)
        except OSError as e:
            raise InputError(option, value, f"{expected} ({directory}: {_reason(e)})") from None
        os.close(fd)
        os.unlink(tmp)


def _reason(e: OSError) -> str:
    return e.strerror or str(e)


def temporary_path(path: str | Path, suffix: str = ".tmp") -> Path:
    """A new, empty temporary file next to ``path`` (hidden, ending in ``suffix``)."""
    path = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    except OSError as e:
        raise OutputError(str(path), _reason(e)) from None
    os.close(fd)
    return Path(tmp)


def commit(tmp: Path, path: str | Path) -> None:
    """Give ``tmp`` the permissions of a newly created file (``mkstemp`` makes it 0600) and
    rename it to ``path``."""
    umask = os.umask(0)
    os.umask(umask)
    try:
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except OSError as e:
        raise OutputError(str(path), _reason(e)) from None


@contextlib.contextmanager
def deferred_interrupts() -> Iterator[None]:
    """Hold Ctrl-C (SIGINT) and SIGTERM until the block ends, then act on them as their handlers
    would have: for a block that must not stop half-way (a temporary file created but not yet
    known to the code that removes it, a file being renamed into place).

    The handlers are swapped, not the signal mask: Python runs handlers in the main thread
    whichever thread the signal reached (OpenGL's threads included). Outside the main thread
    this is a no-op (handlers can only be set there, and run only there).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received: list[int] = []
    held = (signal.SIGINT, signal.SIGTERM)
    previous = {s: signal.signal(s, lambda signum, frame: received.append(signum)) for s in held}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        for signum in dict.fromkeys(received):
            handler = previous[signum]
            if callable(handler):
                handler(signum, None)
            elif handler == signal.SIG_DFL:
                os.kill(os.getpid(), signum)


def atomic_write(path: str | Path, write: Callable[[BinaryIO], None]) -> None:
    """Call ``write(f)`` on a temporary file next to ``path``, then rename it to ``path``.

    The file is either written completely or not at all, also when Ctrl-C arrives meanwhile (it
    is acted on once the file is in place). An ``OSError`` (disk full, ...) becomes
    :class:`OutputError`; the temporary file is removed."""
    with deferred_interrupts():
        tmp = temporary_path(path)
        try:
            with open(tmp, "wb") as f:
                write(f)
                f.flush()
                os.fsync(f.fileno())
            commit(tmp, path)
        except OSError as e:
            tmp.unlink(missing_ok=True)
            raise OutputError(str(path), _reason(e)) from None
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise


def write_json(path: str | Path, obj: Any) -> None:
    """Write ``obj`` as indented JSON, atomically."""
    data = (json.dumps(jsonable(obj), indent=1, allow_nan=False) + "\n").encode()
    atomic_write(path, lambda f: f.write(data))
