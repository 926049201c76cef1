"""Episode files: one benchmark episode's metrics as strict JSON, read back on resume.

``OUT/episodes/<variant>/<config>/seed<N>.json`` holds the metrics
:func:`~handqp.bench.episode_job.run_job` returns (missing values as ``null``), written
atomically. :func:`read_episode` checks a stored file before the benchmark trusts
it: strict JSON, an object, every metric the report needs with the right type, and
the configuration, variant and seed of its path. A file that fails is damaged:
:func:`set_aside` renames it to ``seed<N>.json.damaged`` (``.damaged1``, ... if that
exists) and the episode runs again.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from handqp.errors import DamagedEpisodeFile
from handqp.files import strict_json, write_atomic

__all__ = [
    "DAMAGED_SUFFIX",
    "EPISODE_COUNTS",
    "EPISODE_NUMBERS",
    "read_episode",
    "set_aside",
    "write_episode",
]

DAMAGED_SUFFIX = ".damaged"
"""Suffix a damaged episode file gets when it is set aside."""

EPISODE_COUNTS: tuple[str, ...] = ("seed", "steps", "drops", "regrasps", "fallbacks")
"""Metrics that must be non-negative integers."""

EPISODE_NUMBERS: tuple[str, ...] = (
    "cumulative_reward",
    "clipped_fraction",
    "max_slack",
    "joint_limit_excess_rad",
    "torque_limit_excess_Nm",
    "step_time_median_us",
    "step_time_p99_us",
    "real_time_factor",
)
"""Metrics that must be numbers: ``cumulative_reward`` a finite one, the others a number
or ``null`` (a missing value, e.g. ``time_to_first_goal_s`` when no goal was reached)."""

_OPTIONAL_NUMBERS = (*EPISODE_NUMBERS[1:], "time_to_first_goal_s")


def write_episode(path: Path, metrics: dict[str, object]) -> Path:
    """Write one episode's metrics to ``path`` as strict JSON, atomically.

    Raises:
        OutputError: the file cannot be written (nothing is left under its name).
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_atomic(path, strict_json(metrics) + "\n")


def _number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def read_episode(
    path: Path, config: str | None = None, variant: str | None = None, seed: int | None = None
) -> dict[str, object]:
    """The metrics stored in ``path``, checked (see the module docstring).

    Args:
        path: the episode file.
        config, variant, seed: what the file must say it holds (None: not checked).

    Raises:
        DamagedEpisodeFile: the file cannot be read, is not strict JSON, is not an
            object, or lacks a metric or has one of the wrong type; the message names
            the file and the fault.
    """
    name = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise DamagedEpisodeFile(f"episode file {name!r} cannot be read: {err}") from err

    def refuse_constant(token: str) -> object:
        raise ValueError(f"{token} is not strict JSON")

    try:
        stored = json.loads(text, parse_constant=refuse_constant)
    except ValueError as err:
        raise DamagedEpisodeFile(f"episode file {name!r} is not valid JSON: {err}") from err
    if not isinstance(stored, dict):
        raise DamagedEpisodeFile(
            f"episode file {name!r} holds a JSON {type(stored).__name__}, expected an object"
        )
    faults: list[str] = []
    for key in ("config", "variant"):
        if not isinstance(stored.get(key), str):
            faults.append(f"{key} missing or not a string")
    for key in EPISODE_COUNTS:
        value = stored.get(key)
        if not (isinstance(value, int) and not isinstance(value, bool) and value >= 0):
            faults.append(f"{key} missing or not a non-negative integer")
    if not _number(stored.get("cumulative_reward")):
        faults.append("cumulative_reward missing or not a number")
    for key in _OPTIONAL_NUMBERS:
        if key not in stored or not (stored[key] is None or _number(stored[key])):
            faults.append(f"{key} missing or neither a number nor null")
    reward = stored.get("cumulative_reward")
    if _number(reward) and not math.isfinite(float(reward)):  # type: ignore[arg-type]
        faults.append("cumulative_reward is not finite")
    for key, want in (("config", config), ("variant", variant), ("seed", seed)):
        if want is not None and key in stored and stored[key] != want:
            faults.append(f"{key} is {stored[key]!r}, its path says {want!r}")
    if faults:
        raise DamagedEpisodeFile(f"episode file {name!r} is incomplete: {'; '.join(faults)}")
    return stored


def set_aside(path: Path) -> Path:
    """Rename a damaged episode file to ``<name>.damaged`` (numbered if taken)."""
    target = path.with_name(path.name + DAMAGED_SUFFIX)
    k = 0
    while target.exists():
        k += 1
        target = path.with_name(f"{path.name}{DAMAGED_SUFFIX}{k}")
    path.replace(target)
    return target
