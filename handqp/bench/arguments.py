"""The arguments of a benchmark run: their ranges and the check of every one.

:func:`check_benchmark_arguments` runs before anything else in
:func:`~handqp.bench.runner.run_benchmark` and ``handqp bench``; each message names
the command-line option and what is valid.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from handqp.bench.configs import CONFIGS, VARIANTS
from handqp.bench.executors import EXECUTORS, ray_available
from handqp.errors import InvalidInput
from handqp.rrc.trajectory import EPISODE_LENGTH
from handqp.sim.engine import ENGINES

__all__ = ["MAX_EPISODES", "MAX_SEED", "MAX_STEPS", "check_benchmark_arguments"]

MAX_EPISODES = 100_000
"""Most episodes per configuration and variant in one benchmark."""

MAX_SEED = 2**32 - 1
"""Largest trajectory seed (``seed + episodes - 1`` must not exceed it)."""

MAX_STEPS = EPISODE_LENGTH
"""Most steps per benchmark episode: one RRC 2021 episode (120 000 steps, 2 min)."""


def _unique_names(names: Sequence[str], valid: dict[str, object], what: str) -> list[str]:
    names = list(names)
    if not names:
        raise InvalidInput(f"{what}: give at least one name; valid: {', '.join(valid)}")
    for name in names:
        if name not in valid:
            raise InvalidInput(f"{what}: unknown {name!r}; valid: {', '.join(valid)}")
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise InvalidInput(
            f"{what}: {', '.join(repr(n) for n in twice)} given more than once; give each name once"
        )
    return names


def _whole(value: object, what: str, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise InvalidInput(f"{what} must be an integer in {low}..{high}, got {value!r}")
    if not low <= int(value) <= high:
        raise InvalidInput(f"{what} must be in {low}..{high}, got {value}")
    return int(value)


def check_benchmark_arguments(
    *,
    configs: Sequence[str],
    variants: Sequence[str],
    episodes: int,
    seed: int,
    steps: int,
    workers: int,
    executor: str = "process",
    address: str | None = None,
    engine: str = "mujoco",
) -> None:
    """Check the arguments of :func:`run_benchmark` (names, ranges, executor).

    Raises:
        InvalidInput: the first argument out of its range, an unknown or repeated
            name, or an executor that is not available; the message names the
            command-line option and what is valid.
    """
    _unique_names(configs, CONFIGS, "--configs")  # type: ignore[arg-type]
    _unique_names(variants, VARIANTS, "--variant")  # type: ignore[arg-type]
    _whole(episodes, "--episodes", 1, MAX_EPISODES)
    _whole(seed, "--seed", 0, MAX_SEED)
    if seed + episodes - 1 > MAX_SEED:
        raise InvalidInput(
            f"--seed + --episodes - 1 must be at most {MAX_SEED}, got {seed + episodes - 1}"
        )
    _whole(steps, "--steps", 1, MAX_STEPS)
    _whole(workers, "--workers", 1, 256)
    if executor not in EXECUTORS:
        raise InvalidInput(f"--executor: unknown {executor!r}; valid: {', '.join(EXECUTORS)}")
    if address is not None and executor != "ray":
        raise InvalidInput("--address: a Ray cluster address needs --executor ray")
    if address is not None and not (isinstance(address, str) and address.strip()):
        raise InvalidInput(f"--address must be a Ray address such as 'auto', got {address!r}")
    if executor == "ray" and not ray_available():
        raise InvalidInput("--executor ray needs Ray: pip install 'handqp[ray]'")
    if engine not in ENGINES:
        raise InvalidInput(f"--engine: unknown {engine!r}; valid: {', '.join(ENGINES)}")
