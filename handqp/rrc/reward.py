"""Per-step cost and reward of the RRC 2021 task ``move_cube_on_trajectory``.

The cost of one step compares the goal with the cube centre position [m]::

    cost = (||goal_xy - cube_xy|| / XY_RANGE + |goal_z - cube_z| / Z_RANGE) / 2

with ``XY_RANGE = 0.39`` m (the arena diameter) and ``Z_RANGE = 0.1`` m. The reward
is ``-cost``; an episode's score is the sum of its step rewards.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from handqp.compiled import kernel
from handqp.errors import InvalidInput

__all__ = [
    "XY_RANGE",
    "Z_RANGE",
    "cumulative_reward",
    "offset_cost",
    "record_rewards",
    "step_cost",
    "step_reward",
    "step_rewards",
]

XY_RANGE: float = 0.39
"""Normaliser of the horizontal distance [m] (the arena diameter)."""

Z_RANGE: float = 0.1
"""Normaliser of the vertical distance [m]."""


def _as_positions(value: Any, name: str) -> np.ndarray:
    """Convert ``value`` to a finite float array of shape (3,) or (k, 3) [m]."""
    try:
        array = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise InvalidInput(f"{name} must be a (3,) or (k, 3) array of numbers [m]") from exc
    if array.dtype.kind not in "iuf":
        raise InvalidInput(
            f"{name} must be numbers [m]; got dtype {array.dtype}; "
            "expected a (3,) or (k, 3) float array"
        )
    if not (array.ndim in (1, 2) and array.shape[-1] == 3):
        raise InvalidInput(f"{name} must have shape (3,) or (k, 3); got shape {array.shape}")
    array = array.astype(np.float64)
    if not np.isfinite(array).all():
        raise InvalidInput(f"{name} has a non-finite entry; positions must be finite [m]")
    return array


def _check_pair(goal: Any, cube_position: Any) -> tuple[np.ndarray, np.ndarray]:
    goal = _as_positions(goal, "goal")
    cube = _as_positions(cube_position, "cube_position")
    if goal.shape != cube.shape:
        raise InvalidInput(
            f"goal has shape {goal.shape} but cube_position has shape {cube.shape}; "
            "they must have the same shape, (3,) or (k, 3)"
        )
    return goal, cube


@kernel(inline="always")
def offset_cost(dx: float, dy: float, dz: float) -> float:
    """The cost of the offset (dx, dy, dz) = goal - cube centre [m] (:func:`step_cost`)."""
    return (np.hypot(dx, dy) / XY_RANGE + np.abs(dz) / Z_RANGE) / 2.0


@kernel
def _costs(goals: np.ndarray, cubes: np.ndarray, out: np.ndarray) -> None:
    for k in range(goals.shape[0]):
        out[k] = offset_cost(
            goals[k, 0] - cubes[k, 0], goals[k, 1] - cubes[k, 1], goals[k, 2] - cubes[k, 2]
        )


def _cost(goal: np.ndarray, cube: np.ndarray) -> np.ndarray:
    """:func:`offset_cost` of float64 arrays of shape (3,) (a 0-d result) or (k, 3)."""
    goals = np.ascontiguousarray(goal).reshape(-1, 3)
    out = np.empty(goals.shape[0])
    _costs(goals, np.ascontiguousarray(cube).reshape(-1, 3), out)
    return out.reshape(goal.shape[:-1])


def step_cost(goal: np.ndarray, cube_position: np.ndarray) -> float | np.ndarray:
    """Cost of the cube centre ``cube_position`` [m] relative to ``goal`` [m].

    ``cost = (||goal_xy - cube_xy|| / 0.39 + |goal_z - cube_z| / 0.1) / 2``
    (dimensionless, >= 0). Both arguments have shape (3,), giving a float, or both
    (k, 3), giving an array of shape (k,). Mismatched or wrong shapes and non-finite
    entries raise :class:`~handqp.errors.InvalidInput`.
    """
    goal, cube = _check_pair(goal, cube_position)
    cost = _cost(goal, cube)
    return float(cost) if cost.ndim == 0 else cost


def step_reward(goal: np.ndarray, cube_position: np.ndarray) -> float | np.ndarray:
    """Reward of one step or of k steps: ``-step_cost(goal, cube_position)``.

    Shapes and errors as for :func:`step_cost`; positions in [m].
    """
    cost = step_cost(goal, cube_position)
    return -cost


def step_rewards(goals: np.ndarray, cube_positions: np.ndarray) -> np.ndarray:
    """The rewards of k steps, shape (k,), from float64 arrays of shape (k, 3) [m],
    unchecked: :func:`step_reward`'s values, for a caller whose arrays are already
    that (the episode loop, a few steps at a time); any other caller uses
    :func:`step_reward`."""
    return -_cost(goals, cube_positions)


@kernel
def record_rewards(
    goals: np.ndarray,
    positions: np.ndarray,
    first: int,
    last: int,
    goal_log: np.ndarray,
    reward_log: np.ndarray,
) -> None:
    """The rewards of steps ``first`` to ``last - 1`` into ``reward_log``, and their
    goals into ``goal_log``, unchecked (the episode loop, a few steps at a time).

    Args:
        goals: the goal of each step, float64 (k, 3) [m].
        positions: the scored cube position of each step, float64 (k, 3) [m].
        first, last: the steps to record, ``0 <= first < last <= k``.
        goal_log: (k, 3): rows ``first:last`` get the goals [m].
        reward_log: (k,): entries ``first:last`` get the rewards, -:func:`offset_cost`.
    """
    for k in range(first, last):
        reward_log[k] = -offset_cost(
            goals[k, 0] - positions[k, 0],
            goals[k, 1] - positions[k, 1],
            goals[k, 2] - positions[k, 2],
        )
        goal_log[k, 0] = goals[k, 0]
        goal_log[k, 1] = goals[k, 1]
        goal_log[k, 2] = goals[k, 2]


def cumulative_reward(goals: np.ndarray, cube_positions: np.ndarray) -> float:
    """Sum of the step rewards of a run, goals and cube positions (k, 3) [m].

    A (3,) pair counts as one step. For a full RRC episode ``k`` is 120 000 steps;
    the RRC 2021 scores are this sum (e.g. about -6000 to -10 000 for good
    controllers). Shapes and errors as for :func:`step_cost`.
    """
    goals, cubes = _check_pair(goals, cube_positions)
    return -float(np.sum(_cost(goals, cubes)))
