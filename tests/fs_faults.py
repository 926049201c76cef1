"""File-system faults for tests: a read-only folder and a nearly full disk.

Where the tests run as root and may mount, both are real: a small tmpfs mounted
read-only, or a 64 KiB tmpfs. Otherwise a read-only folder is a folder without write
permission (which binds a non-root user), and a full disk cannot be made (the caller
falls back to a monkeypatched write or skips).
"""

from __future__ import annotations

import contextlib
import os
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest


def _mount(folder: Path, options: str) -> bool:
    try:
        result = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(folder)],
            capture_output=True,
            timeout=10,
        )
    except (OSError, subprocess.TimeoutExpired):
        return False
    return result.returncode == 0


def _unmount(folder: Path) -> None:
    subprocess.run(["umount", str(folder)], capture_output=True, timeout=10)


@contextlib.contextmanager
def read_only_folder(base: Path) -> Iterator[Path]:
    """A folder nothing can be written into (skips the test if none can be made)."""
    folder = base / "read-only"
    folder.mkdir()
    if _mount(folder, "ro,size=64k"):
        try:
            yield folder
        finally:
            _unmount(folder)
        return
    if os.geteuid() == 0:
        pytest.skip("root cannot mount a read-only tmpfs here, and ignores permissions")
    folder.chmod(0o555)
    try:
        yield folder
    finally:
        folder.chmod(0o755)


@contextlib.contextmanager
def small_disk(base: Path, size: str = "64k") -> Iterator[Path | None]:
    """A mounted tmpfs of ``size`` (None where mounting is not possible)."""
    folder = base / "small-disk"
    folder.mkdir()
    if not _mount(folder, f"size={size}"):
        yield None
        return
    try:
        yield folder
    finally:
        _unmount(folder)
