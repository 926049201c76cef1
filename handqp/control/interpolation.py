"""Sub-goal interpolation: the reference the cube PID tracks on the way to a goal.

Every interpolator answers ``subgoal(cube_position, goal) -> (3,)`` once per control
step and detects goal changes itself (the goal moved by more than
``change_distance``). Three are offered for the ablation:

* :class:`NoInterpolation`: the active goal itself (the seed's RRC 2020 behaviour).
* :class:`LinearInterpolation`: the paper's N equidistant sub-goals on the segment
  from the cube position at the goal change to the new goal; the last one is exactly
  the goal.
* :class:`MovingSubgoal`: the code's variant, a sub-goal at most ``max_distance``
  ahead of the cube on the line toward the goal.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

import numpy as np

from handqp.control import move_kernel
from handqp.control.vectors import moved as _moved
from handqp.errors import InvalidInput

__all__ = ["Interpolator", "LinearInterpolation", "MovingSubgoal", "NoInterpolation"]


def _vector(name: str, value: np.ndarray) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.shape != (3,) or not np.all(np.isfinite(array)):
        raise InvalidInput(f"{name} must be a finite vector of shape (3,) [m], got {array!r}")
    return array


def _positive(name: str, value: float, allow_zero: bool = False) -> float:
    if not isinstance(value, (int, float)) or not math.isfinite(value):
        raise InvalidInput(f"{name} must be a finite number [m], got {value!r}")
    if value < 0 or (value == 0 and not allow_zero):
        raise InvalidInput(f"{name} must be {'>= 0' if allow_zero else '> 0'} [m], got {value}")
    return float(value)


class Interpolator(ABC):
    """Base of the sub-goal generators.

    Args:
        change_distance: a goal that moved by more than this counts as a new goal [m].
    """

    def __init__(self, change_distance: float = 1e-6) -> None:
        self.change_distance = _positive("change_distance", change_distance, allow_zero=True)
        self._goal: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the current goal; the next call starts afresh from the cube position."""
        self._goal = None

    def subgoal(self, cube_position: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """The sub-goal for this step, shape (3,) [m].

        Args:
            cube_position: current cube centre, shape (3,) [m].
            goal: the active goal of the trajectory, shape (3,) [m].
        """
        cube = _vector("cube_position", cube_position)
        target = _vector("goal", goal)
        return self._advance(cube, target)

    def _advance(self, cube_position: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """:meth:`subgoal` for checked float arrays (the outer loop's fast path)."""
        if self._goal is None or _moved(goal, self._goal, self.change_distance):
            self._goal = goal.copy()
            self._on_new_goal(cube_position, goal)
        return self._subgoal(cube_position, goal)

    def _on_new_goal(self, cube_position: np.ndarray, goal: np.ndarray) -> None:
        """Hook called when a new goal is seen (after reset, or when it moves)."""
        del cube_position, goal  # nothing to remember by default

    @abstractmethod
    def _subgoal(self, cube_position: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """Return the sub-goal for validated inputs."""


class _CompiledInterpolator(Interpolator):
    """A built-in interpolator: goal-change detection and sub-goal in one compiled
    call (:func:`~handqp.control.move_kernel.subgoal_step`) on state kept in arrays,
    which the outer loop's MoveToGoal step also calls directly."""

    _kind = move_kernel.KIND_NONE

    def __init__(
        self,
        change_distance: float = 1e-6,
        *,
        tolerance: float = 0.0,
        max_steps_per_point: int | None = None,
        max_distance: float = 0.0,
        n_points: int = 1,
    ) -> None:
        super().__init__(change_distance)
        steps = -1.0 if max_steps_per_point is None else float(max_steps_per_point)
        self._params = np.array([self.change_distance, tolerance, steps, max_distance])
        self._state = np.zeros(move_kernel.SUB_SIZE)
        self._points = np.zeros((n_points, 3))

    def reset(self) -> None:
        """Forget the current goal; the next call starts afresh from the cube position."""
        super().reset()
        self._state[:] = 0.0

    def _advance(self, cube_position: np.ndarray, goal: np.ndarray) -> np.ndarray:
        out = np.empty(3)
        move_kernel.subgoal_step(
            self._kind, self._params, self._state, self._points, cube_position, goal, out
        )
        return out

    def _subgoal(self, cube_position: np.ndarray, goal: np.ndarray) -> np.ndarray:
        return self._advance(cube_position, goal)


class NoInterpolation(_CompiledInterpolator):
    """The active goal, directly."""

    def __repr__(self) -> str:
        return "NoInterpolation()"


class LinearInterpolation(_CompiledInterpolator):
    """The paper's N equidistant sub-goals on the line to the new goal.

    When a new goal g appears with the cube at c0, the sub-goals are
    ``c0 + k / N (g - c0)`` for k = 1..N (the last one is g exactly, not a rounded
    sum). The current sub-goal advances to the next once the cube is within
    ``tolerance`` of it, or after ``max_steps_per_point`` calls on it if that is set
    (a time schedule as a fallback, so a sub-goal the cube cannot reach does not
    stall the motion). The paper says neither; position-based advance is the default.

    Args:
        n_points: number of sub-goals N >= 1.
        tolerance: advance when ``||cube - subgoal|| <`` this [m].
        max_steps_per_point: advance after this many steps on one sub-goal (None:
            never by time).
        change_distance: see :class:`Interpolator` [m].
    """

    _kind = move_kernel.KIND_LINEAR

    def __init__(
        self,
        n_points: int = 10,
        tolerance: float = 0.01,
        max_steps_per_point: int | None = None,
        change_distance: float = 1e-6,
    ) -> None:
        if isinstance(n_points, bool) or not isinstance(n_points, int) or n_points < 1:
            raise InvalidInput(f"n_points must be an int >= 1, got {n_points!r}")
        if max_steps_per_point is not None and (
            not isinstance(max_steps_per_point, int) or max_steps_per_point < 1
        ):
            raise InvalidInput(
                f"max_steps_per_point must be None or an int >= 1, got {max_steps_per_point!r}"
            )
        tolerance = _positive("tolerance", tolerance, allow_zero=True)
        super().__init__(
            change_distance,
            tolerance=tolerance,
            max_steps_per_point=max_steps_per_point,
            n_points=n_points,
        )
        self.n_points = n_points
        self.tolerance = tolerance
        self.max_steps_per_point = max_steps_per_point

    def __repr__(self) -> str:
        return (
            f"LinearInterpolation(n_points={self.n_points}, tolerance={self.tolerance}, "
            f"max_steps_per_point={self.max_steps_per_point})"
        )

    @property
    def points(self) -> np.ndarray:
        """The sub-goals of the current goal, shape (N, 3) [m] (empty before the first call)."""
        if self._state[move_kernel.SUB_HAS_GOAL] == 0.0:
            return np.empty((0, 3))
        return self._points.copy()

    @property
    def index(self) -> int:
        """Index of the current sub-goal in :attr:`points`."""
        return int(self._state[move_kernel.SUB_INDEX])


class MovingSubgoal(_CompiledInterpolator):
    """A sub-goal at most ``max_distance`` ahead of the cube toward the goal.

    .. math::

        s = c + \\min(d_{max}, \\lVert g - c \\rVert) \\frac{g - c}{\\lVert g - c \\rVert}

    recomputed every step (s = g once the cube is within ``max_distance``).

    Args:
        max_distance: the look-ahead cap d_max [m] (7 cm by default).
        change_distance: see :class:`Interpolator` [m].
    """

    _kind = move_kernel.KIND_MOVING

    def __init__(self, max_distance: float = 0.07, change_distance: float = 1e-6) -> None:
        max_distance = _positive("max_distance", max_distance)
        super().__init__(change_distance, max_distance=max_distance)
        self.max_distance = max_distance

    def __repr__(self) -> str:
        return f"MovingSubgoal(max_distance={self.max_distance})"
