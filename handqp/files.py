"""Result files written safely: atomic replacement and strict JSON.

A file is written to a temporary file beside its final name (unique per process:
``.<name>.<random>.tmp``), flushed to the disk with ``fsync`` and moved onto the
final name with :func:`os.replace`. A reader therefore sees either the old file or
the complete new one, never a half-written file; a write that fails (a full disk, a
read-only folder) removes its temporary file and raises :class:`OutputError`.

JSON is strict (RFC 8259): NaN and infinities become ``null``, numpy scalars and
arrays become numbers and lists.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO

import numpy as np

from handqp.errors import OutputError

__all__ = [
    "TEMPORARY_SUFFIX",
    "check_writable_folder",
    "strict_json",
    "to_json_value",
    "write_atomic",
    "write_atomic_with",
]

# the permissions a new file gets under this process's umask (mkstemp's are 0600)
_UMASK = os.umask(0)
os.umask(_UMASK)
_FILE_MODE = 0o666 & ~_UMASK

TEMPORARY_SUFFIX = ".tmp"
"""Suffix of the temporary files :func:`write_atomic` creates (``.<name>.<random>.tmp``)."""


def to_json_value(value: object) -> object:
    """``value`` with NaN/inf as None, numpy scalars and arrays as Python numbers and lists.

    Dicts (keys as strings), lists and tuples are converted recursively.
    """
    if isinstance(value, dict):
        return {str(k): to_json_value(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_json_value(v) for v in value]
    if isinstance(value, np.ndarray):
        return [to_json_value(v) for v in value.tolist()]
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        x = float(value)
        return x if math.isfinite(x) else None
    return value


def strict_json(value: object, indent: int | None = 1) -> str:
    """``value`` as strict JSON text (NaN and infinities as ``null``)."""
    return json.dumps(to_json_value(value), indent=indent, allow_nan=False)


@contextmanager
def _temporary_beside(path: Path) -> Iterator[tuple[IO[bytes], Path]]:
    """An open temporary file in ``path``'s folder; moved onto ``path`` on success."""
    try:
        fd, name = tempfile.mkstemp(
            dir=path.parent, prefix=f".{path.name}.", suffix=TEMPORARY_SUFFIX
        )
    except OSError as err:
        raise OutputError(f"cannot write {str(path)!r}: {err.strerror or err}") from err
    tmp = Path(name)
    try:
        os.fchmod(fd, _FILE_MODE)
        with os.fdopen(fd, "wb") as handle:
            yield handle, tmp
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise OutputError(f"cannot write {str(path)!r}: {err.strerror or err}") from err
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_atomic(path: str | Path, data: bytes | str) -> Path:
    """Write ``data`` to ``path`` atomically (see the module docstring); return the path.

    Raises:
        OutputError: the folder is missing or not writable, or the disk is full; no
            file is left under ``path`` or beside it.
    """
    path = Path(path)
    payload = data.encode() if isinstance(data, str) else data
    with _temporary_beside(path) as (handle, _):
        handle.write(payload)
    return path


def write_atomic_with(path: str | Path, write: Callable[[IO[bytes]], object]) -> Path:
    """Like :func:`write_atomic`, with ``write(file)`` filling the open binary file."""
    path = Path(path)
    with _temporary_beside(path) as (handle, _):
        write(handle)
    return path


def check_writable_folder(folder: str | Path, what: str, create: bool = True) -> Path:
    """Make sure ``folder`` is (or can be created as) a folder handqp can write into.

    The folder is created (with its parents) when ``create``, then a small file is
    written, synced and removed.

    Args:
        folder: the folder.
        what: how the folder is named in messages, e.g. "--out".
        create: create the folder if it does not exist.

    Returns:
        The folder as a :class:`~pathlib.Path`.

    Raises:
        OutputError: the path is a file, does not exist (``create`` False), cannot be
            created, or is not writable (read-only file system, full disk, permissions).
    """
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise OutputError(f"{what}: {str(folder)!r} is a file, not a folder")
    if not folder.exists():
        if not create:
            raise OutputError(f"{what}: folder {str(folder)!r} does not exist")
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise OutputError(
                f"{what}: cannot create folder {str(folder)!r}: {err.strerror or err}"
            ) from err
    try:
        probe = write_atomic(folder / f".handqp-write-test-{os.getpid()}", b"handqp\n")
        probe.unlink()
    except OutputError as err:
        reason = err.__cause__.strerror if isinstance(err.__cause__, OSError) else err
        raise OutputError(f"{what}: cannot write into {str(folder)!r}: {reason}") from err
    except OSError as err:
        raise OutputError(
            f"{what}: cannot write into {str(folder)!r}: {err.strerror or err}"
        ) from err
    return folder
