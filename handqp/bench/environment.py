"""What a benchmark ran with: date, command, Python and the versions of its packages.

Stored in every ``results.json`` (key ``"environment"``) so that a published table
names the software that produced it and a rerun can be checked against it.
"""

from __future__ import annotations

import platform
import sys
from collections.abc import Sequence
from datetime import datetime, timezone
from importlib import metadata

__all__ = ["PACKAGES", "environment"]

PACKAGES: tuple[str, ...] = (
    "handqp",
    "numpy",
    "scipy",
    "numba",
    "pin",
    "mujoco",
    "daqp",
    "qpsolvers",
    "osqp",
    "proxsuite",
    "robot-properties-fingers",
    "trifinger-simulation",
    "pybullet",
    "ray",
)
"""Distributions whose versions a benchmark records (``null`` when not installed)."""


def _version(distribution: str) -> str | None:
    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return None


def environment(argv: Sequence[str] | None = None) -> dict[str, object]:
    """The run's environment as a JSON-ready dict.

    Args:
        argv: the command line to record; ``sys.argv`` when None.

    Returns:
        ``{"date": ISO 8601 UTC, "command": str, "python": str, "platform": str,
        "packages": {distribution: version or None}}``.
    """
    args = list(sys.argv if argv is None else argv)
    if args:
        args[0] = "handqp" if args[0].endswith(("handqp", "__main__.py")) else args[0]
    return {
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "command": " ".join(args),
        "python": platform.python_version(),
        "platform": f"{platform.system()} {platform.machine()}",
        "packages": {name: _version(name) for name in PACKAGES},
    }
