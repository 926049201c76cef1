"""What a benchmark ran with: date, Python and the versions of its packages.

Stored in every ``results.json`` (key ``"environment"``) so that a published table
names the software that produced it and a rerun can be checked against it.
"""

from __future__ import annotations

import platform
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


def environment() -> dict[str, object]:
    """The running environment as a JSON-ready dict.

    Returns:
        ``{"date": ISO 8601 UTC, "python": str, "platform": str,
        "packages": {distribution: version or None}}``.
    """
    return {
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "python": platform.python_version(),
        "platform": f"{platform.system()} {platform.machine()}",
        "packages": {name: _version(name) for name in PACKAGES},
    }
