"""The goal space of the RRC 2021 stage-1 task: where a goal may lie, and sampling it.

Every goal lies in the cylinder ``hypot(x, y) <= GOAL_RADIUS``,
``GOAL_Z_MIN <= z <= GOAL_Z_MAX`` [m] (with :data:`GOAL_TOLERANCE` of slack for values
read back from text); :func:`sample_goal` draws goals area-uniformly from it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from handqp.errors import GoalOutOfRange, InvalidInput
from handqp.rrc.world import CUBE_HALF_SIZE, CUBE_SIZE

__all__ = [
    "ARENA_RADIUS",
    "GOAL_RADIUS",
    "GOAL_TOLERANCE",
    "GOAL_Z_MAX",
    "GOAL_Z_MIN",
    "check_goals_in_goal_space",
    "check_rng",
    "sample_goal",
]

ARENA_RADIUS: float = 0.195
"""Radius of the arena floor [m]."""

GOAL_RADIUS: float = ARENA_RADIUS - CUBE_SIZE * math.sqrt(3) / 2
"""Radius of the disc the goal's x, y must lie in [m] (about 0.1387)."""

GOAL_Z_MIN: float = CUBE_HALF_SIZE
"""Lowest goal height [m]: the cube resting on the floor."""

GOAL_Z_MAX: float = 0.1
"""Highest goal height [m]."""

GOAL_TOLERANCE: float = 1e-9
"""Slack allowed on the goal-space bounds [m], for values read back from text."""


def goal_range_text() -> str:
    """The goal space in words, for error messages."""
    return (
        f"valid goals have hypot(x, y) <= {GOAL_RADIUS:.6f} m and "
        f"{GOAL_Z_MIN} m <= z <= {GOAL_Z_MAX} m"
    )


def check_goals_in_goal_space(goals: np.ndarray) -> None:
    """Raise :class:`~handqp.errors.GoalOutOfRange` naming the first of the finite
    (n, 3) ``goals`` [m] that lies outside the goal space."""
    radius = np.hypot(goals[:, 0], goals[:, 1])
    for i in range(goals.shape[0]):
        if radius[i] > GOAL_RADIUS + GOAL_TOLERANCE:
            raise GoalOutOfRange(
                f"goal {i} {goals[i].tolist()} has hypot(x, y) = {radius[i]:.6f} m, "
                f"outside the goal disc; {goal_range_text()}"
            )
        z = goals[i, 2]
        if not GOAL_Z_MIN - GOAL_TOLERANCE <= z <= GOAL_Z_MAX + GOAL_TOLERANCE:
            raise GoalOutOfRange(
                f"goal {i} {goals[i].tolist()} has z = {z} m, outside "
                f"[{GOAL_Z_MIN}, {GOAL_Z_MAX}] m; {goal_range_text()}"
            )


def check_rng(rng: Any) -> None:
    """Raise :class:`~handqp.errors.InvalidInput` unless ``rng`` is a numpy Generator."""
    if not isinstance(rng, np.random.Generator):
        raise InvalidInput(
            f"rng must be a numpy.random.Generator (e.g. np.random.default_rng(seed)); "
            f"got {type(rng).__name__}"
        )


def sample_goal(rng: np.random.Generator) -> np.ndarray:
    """Sample one goal position uniformly from the goal space, shape (3,) [m].

    x, y are area-uniform in the disc of radius :data:`GOAL_RADIUS` [m]
    (``r = GOAL_RADIUS * sqrt(U)``, angle uniform in [0, 2 pi)); z is uniform
    between :data:`GOAL_Z_MIN` and :data:`GOAL_Z_MAX` [m]. ``rng`` must be a
    :class:`numpy.random.Generator`, else :class:`~handqp.errors.InvalidInput`.
    """
    check_rng(rng)
    r = GOAL_RADIUS * math.sqrt(rng.uniform(0.0, 1.0))
    theta = rng.uniform(0.0, 2.0 * math.pi)
    z = rng.uniform(GOAL_Z_MIN, GOAL_Z_MAX)
    return np.array([r * math.cos(theta), r * math.sin(theta), z])
