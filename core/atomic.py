"""Atomic writes: every output of batbot is written to a temporary name beside its target and renamed
over it, so a file is either whole or absent (an interrupted run loses nothing it had finished).

A path that cannot be created or written is an OutputError (one line naming the path, exit 2); the commands
check their output folder before any work (`writable_dir`, `writable_file`), so nothing is computed for
nothing.
"""

from __future__ import annotations

import os
import secrets
import tempfile
from collections.abc import Callable
from pathlib import Path

from .errors import OutputError


def _reason(exc: OSError) -> str:
    if isinstance(exc, FileExistsError | NotADirectoryError):
        return "a file is in the way of the folder"
    return exc.strerror or type(exc).__name__


def _unwritable_reason(folder: Path) -> str | None:
    """Why `folder` cannot be created or written in (None when it can): it is made, then a probe file written."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".batbot-probe-"):
            pass
    except OSError as exc:
        return _reason(exc)
    return None


def writable_dir(path: Path, field: str = "--out") -> Path:
    """`path` as a folder batbot can write in (created with its parents if missing), made absolute; OutputError
    naming `field` and the path otherwise."""
    path = Path(path).expanduser().absolute()
    reason = _unwritable_reason(path)
    if reason is not None:
        raise OutputError(field, f"{str(path)!r} cannot be created or written as a folder ({reason})")
    return path


def writable_file(path: Path, field: str = "--out") -> Path:
    """`path` as a file batbot can write (its folder created if missing; not an existing folder), absolute."""
    path = Path(path).expanduser().absolute()
    if path.is_dir():
        raise OutputError(field, f"{str(path)!r} is a folder; give a file name")
    reason = _unwritable_reason(path.parent)
    if reason is not None:
        raise OutputError(field, f"{str(path)!r} cannot be written: its folder cannot be created or written ({reason})")
    return path


def write_atomic(path: Path, write: Callable[[Path], None]) -> Path:
    """Call write(temporary path) beside `path`, then rename it over `path`; the temporary file is
    removed if writing fails. The temporary name keeps the suffix (writers that look at it still work).
    An OSError of the file system (no folder possible, no permission, no space) is an OutputError."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp{path.suffix}")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write(tmp)
        os.replace(tmp, path)
    except OSError as exc:
        _remove(tmp)
        raise OutputError(str(path), f"cannot be written ({_reason(exc)})") from exc
    except BaseException:
        _remove(tmp)
        raise
    return path


def _remove(tmp: Path) -> None:
    try:
        tmp.unlink(missing_ok=True)
    except OSError:  # the folder itself may be what failed
        pass


def write_text(path: Path, text: str) -> Path:
    """UTF-8 text, atomically."""
    return write_atomic(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))
