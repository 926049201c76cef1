"""Metrics of benchmark episodes, computed from episode logs (pure numpy)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from handqp.errors import InvalidInput

__all__ = [
    "joint_limit_excess",
    "reward_statistics",
    "time_to_first_goal",
    "torque_limit_excess",
]


def time_to_first_goal(
    t: np.ndarray, cube_position: np.ndarray, goal: np.ndarray, tolerance: float = 0.02
) -> float:
    """First time [s] the cube centre is within ``tolerance`` [m] of the first goal.

    Only steps while the first goal is active count; NaN if it is never reached.
    """
    t = np.asarray(t, dtype=float)
    cube = np.asarray(cube_position, dtype=float)
    goal = np.asarray(goal, dtype=float)
    if cube.shape != goal.shape or cube.ndim != 2 or cube.shape[1] != 3 or len(t) != len(cube):
        raise InvalidInput(
            f"t (k,), cube_position and goal (k, 3) must match, got {t.shape}, "
            f"{cube.shape}, {goal.shape}"
        )
    if len(t) == 0:
        return math.nan
    first = np.all(goal == goal[0], axis=1)
    first_end = len(first) if first.all() else int(np.argmin(first))
    near = np.linalg.norm(cube[:first_end] - goal[0], axis=1) < tolerance
    return float(t[int(np.argmax(near))]) if near.any() else math.nan


def joint_limit_excess(q: np.ndarray, q_min: np.ndarray, q_max: np.ndarray) -> float:
    """Largest violation of the joint limits over a log, 0 if none [rad]."""
    q = np.asarray(q, dtype=float)
    if q.size == 0:
        return 0.0
    excess = np.maximum(np.asarray(q_min) - q, q - np.asarray(q_max))
    return float(max(0.0, excess.max()))


def torque_limit_excess(tau: np.ndarray, tau_max: np.ndarray) -> float:
    """Largest amount by which a commanded torque exceeded its limit, 0 if none [N m]."""
    tau = np.asarray(tau, dtype=float)
    if tau.size == 0:
        return 0.0
    return float(max(0.0, (np.abs(tau) - np.asarray(tau_max)).max()))


def reward_statistics(rewards: Sequence[float] | np.ndarray) -> dict[str, float]:
    """Mean, median and standard deviation (population, ddof 0) of cumulative rewards."""
    values = np.asarray(rewards, dtype=float)
    if values.size == 0:
        return {"mean": math.nan, "median": math.nan, "std": math.nan, "n": 0}
    return {
        "mean": float(values.mean()),
        "median": float(np.median(values)),
        "std": float(values.std()),
        "n": int(values.size),
    }
