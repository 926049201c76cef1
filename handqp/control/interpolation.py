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

from handqp.compiled import kernel
from handqp.control.vectors import distance3, moved_from
from handqp.control.vectors import moved as _moved
from handqp.errors import InvalidInput

__all__ = ["Interpolator", "LinearInterpolation", "MovingSubgoal", "NoInterpolation"]


# the built-in interpolators' kinds and the layout of their state array (subgoal_step)
KIND_NONE = 0
KIND_LINEAR = 1
KIND_MOVING = 2

SUB_GOAL = 0  # 3 entries: the goal the sub-goals were made for
SUB_HAS_GOAL = 3
SUB_INDEX = 4  # linear: index of the current sub-goal
SUB_STEPS = 5  # linear: calls on the current sub-goal
SUB_SIZE = 6


@kernel
def subgoal_step(
    kind: int,
    params: np.ndarray,
    state: np.ndarray,
    points: np.ndarray,
    cube: np.ndarray,
    goal: np.ndarray,
    out: np.ndarray,
) -> None:
    """One step of a built-in interpolator: the sub-goal into ``out`` (3,).

    ``params``: change_distance, tolerance, max_steps_per_point (< 0: none),
    max_distance. ``state``: the ``SUB_*`` layout. ``points``: the (N, 3) sub-goals of a
    linear interpolator (rewritten on a new goal).
    """
    if state[SUB_HAS_GOAL] == 0.0 or moved_from(goal, state, SUB_GOAL, params[0]):
        state[SUB_GOAL : SUB_GOAL + 3] = goal
        state[SUB_HAS_GOAL] = 1.0
        if kind == KIND_LINEAR:
            n = points.shape[0]
            for k in range(n):
                f = (k + 1.0) / n
                for j in range(3):
                    points[k, j] = cube[j] + f * (goal[j] - cube[j])
            points[n - 1] = goal
            state[SUB_INDEX] = 0.0
            state[SUB_STEPS] = 0.0
    if kind == KIND_NONE:
        out[:] = goal
    elif kind == KIND_LINEAR:
        last = points.shape[0] - 1
        index = int(state[SUB_INDEX])
        steps = state[SUB_STEPS]
        while index < last and distance3(cube, points[index]) < params[1]:
            index += 1
            steps = 0.0
        if params[2] >= 0 and index < last and steps >= params[2]:
            index += 1
            steps = 0.0
        state[SUB_INDEX] = index
        state[SUB_STEPS] = steps + 1.0
        out[:] = points[index]
    else:
        distance = distance3(goal, cube)
        if distance <= params[3]:
            out[:] = goal
        else:
            scale = params[3] / distance
            for j in range(3):
                out[j] = cube[j] + (goal[j] - cube[j]) * scale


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

    def advance(self, cube_position: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """:meth:`subgoal` for inputs the caller has checked (finite (3,) float arrays)."""
        return self._advance(cube_position, goal)

    def _advance(self, cube_position: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """:meth:`subgoal` for checked float arrays."""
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
    call (:func:`~handqp.control.subgoal_step`) on state kept in arrays,
    which the outer loop's MoveToGoal step also calls directly. Its parameters live in
    that call's parameter array only; the attributes read and write it."""

    _kind = KIND_NONE

    def __init__(self, change_distance: float = 1e-6, *, n_points: int = 1) -> None:
        # change_distance, tolerance, max_steps_per_point (< 0: none), max_distance
        self._params = np.array([0.0, 0.0, -1.0, 0.0])
        self._state = np.zeros(SUB_SIZE)
        self._points = np.zeros((n_points, 3))
        super().__init__(change_distance)

    @property
    def change_distance(self) -> float:
        """A goal that moved by more than this counts as a new goal [m]."""
        return float(self._params[0])

    @change_distance.setter
    def change_distance(self, value: float) -> None:
        self._params[0] = _positive("change_distance", value, allow_zero=True)

    def reset(self) -> None:
        """Forget the current goal; the next call starts afresh from the cube position."""
        super().reset()
        self._state[:] = 0.0

    def _advance(self, cube_position: np.ndarray, goal: np.ndarray) -> np.ndarray:
        out = np.empty(3)
        subgoal_step(self._kind, self._params, self._state, self._points, cube_position, goal, out)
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

    _kind = KIND_LINEAR

    def __init__(
        self,
        n_points: int = 10,
        tolerance: float = 0.01,
        max_steps_per_point: int | None = None,
        change_distance: float = 1e-6,
    ) -> None:
        if isinstance(n_points, bool) or not isinstance(n_points, int) or n_points < 1:
            raise InvalidInput(f"n_points must be an int >= 1, got {n_points!r}")
        super().__init__(change_distance, n_points=n_points)
        self.tolerance = tolerance
        self.max_steps_per_point = max_steps_per_point

    @property
    def n_points(self) -> int:
        """Number of sub-goals N (fixed at construction)."""
        return self._points.shape[0]

    @property
    def tolerance(self) -> float:
        """Advance when ``||cube - subgoal|| <`` this [m]."""
        return float(self._params[1])

    @tolerance.setter
    def tolerance(self, value: float) -> None:
        self._params[1] = _positive("tolerance", value, allow_zero=True)

    @property
    def max_steps_per_point(self) -> int | None:
        """Advance after this many steps on one sub-goal (None: never by time)."""
        steps = self._params[2]
        return None if steps < 0 else int(steps)

    @max_steps_per_point.setter
    def max_steps_per_point(self, value: int | None) -> None:
        if value is not None and (not isinstance(value, int) or value < 1):
            raise InvalidInput(f"max_steps_per_point must be None or an int >= 1, got {value!r}")
        self._params[2] = -1.0 if value is None else float(value)

    def __repr__(self) -> str:
        return (
            f"LinearInterpolation(n_points={self.n_points}, tolerance={self.tolerance}, "
            f"max_steps_per_point={self.max_steps_per_point})"
        )

    @property
    def points(self) -> np.ndarray:
        """The sub-goals of the current goal, shape (N, 3) [m] (empty before the first call)."""
        if self._state[SUB_HAS_GOAL] == 0.0:
            return np.empty((0, 3))
        return self._points.copy()

    @property
    def index(self) -> int:
        """Index of the current sub-goal in :attr:`points`."""
        return int(self._state[SUB_INDEX])


class MovingSubgoal(_CompiledInterpolator):
    """A sub-goal at most ``max_distance`` ahead of the cube toward the goal.

    .. math::

        s = c + \\min(d_{max}, \\lVert g - c \\rVert) \\frac{g - c}{\\lVert g - c \\rVert}

    recomputed every step (s = g once the cube is within ``max_distance``).

    Args:
        max_distance: the look-ahead cap d_max [m] (7 cm by default).
        change_distance: see :class:`Interpolator` [m].
    """

    _kind = KIND_MOVING

    def __init__(self, max_distance: float = 0.07, change_distance: float = 1e-6) -> None:
        super().__init__(change_distance)
        self.max_distance = max_distance

    @property
    def max_distance(self) -> float:
        """The look-ahead cap d_max [m]."""
        return float(self._params[3])

    @max_distance.setter
    def max_distance(self, value: float) -> None:
        self._params[3] = _positive("max_distance", value)

    def __repr__(self) -> str:
        return f"MovingSubgoal(max_distance={self.max_distance})"
