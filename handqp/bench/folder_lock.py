"""FolderLock: one ``handqp bench`` at a time writes into an output folder.

The lock is an exclusive :func:`fcntl.flock` on ``OUT/.handqp-bench.lock``, which
holds the owner's process id. The operating system releases it when the owner exits
in any way (also ``kill -9``), so a stale lock file never blocks a later run. While
the lock is held no other handqp process writes into the folder, so temporary files
left there by a killed run (``.<name>.<random>.tmp``) are removed on acquiring it.
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path
from types import TracebackType

from handqp.errors import FolderLocked
from handqp.files import TEMPORARY_SUFFIX

__all__ = ["LOCK_NAME", "FolderLock", "remove_temporary_files"]

LOCK_NAME = ".handqp-bench.lock"
"""Name of the lock file inside the output folder."""


def remove_temporary_files(folder: Path) -> list[Path]:
    """Remove the temporary files (``.*.tmp``) under ``folder``; return what was removed."""
    removed = []
    for path in folder.rglob(f".*{TEMPORARY_SUFFIX}"):
        if path.is_file():
            path.unlink(missing_ok=True)
            removed.append(path)
    return removed


class FolderLock:
    """Exclusive lock on an output folder (a context manager).

    Args:
        folder: an existing folder.
        what: how the folder is named in messages (e.g. "--out").

    Raises:
        FolderLocked: on entering, when another process holds the lock; the message
            names that process.
    """

    def __init__(self, folder: str | Path, what: str = "--out") -> None:
        self.folder = Path(folder)
        self.what = what
        self._fd: int | None = None

    def __enter__(self) -> FolderLock:
        path = self.folder / LOCK_NAME
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            owner = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            raise FolderLocked(
                f"{self.what}: {str(self.folder)!r} is in use by another handqp bench "
                f"(pid {owner}); wait for it to finish or choose another folder"
            ) from None
        except BaseException:
            os.close(fd)
            raise
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._fd = fd
        remove_temporary_files(self.folder)
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing the descriptor releases the lock
            self._fd = None
