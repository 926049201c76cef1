"""Goal trajectories of the RRC 2021 stage-1 task ``move_cube_on_trajectory``.

A trajectory is a list of waypoints ``(t, [x, y, z])``: the goal position [m] of the
cube centre, active from control step ``t`` (1 kHz) until the next waypoint starts.
The last goal stays active until the episode ends.

Rules (checked when a :class:`Trajectory` is built):

* at least one waypoint (:class:`~handqp.errors.EmptyTrajectory`);
* the first waypoint starts at step 0 (:class:`~handqp.errors.FirstTimeNotZero`);
* start steps are strictly increasing (:class:`~handqp.errors.NonIncreasingTime`);
* every goal lies in the goal space: ``hypot(x, y) <= GOAL_RADIUS`` and
  ``GOAL_Z_MIN <= z <= GOAL_Z_MAX`` (:class:`~handqp.errors.GoalOutOfRange`);
* start steps are non-negative integers and goals finite numbers, with shapes (n,)
  and (n, 3) (:class:`~handqp.errors.InvalidTrajectory`).
"""

from __future__ import annotations

import json
import numbers
import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from handqp.errors import (
    EmptyTrajectory,
    FirstTimeNotZero,
    HandQPError,
    InvalidInput,
    InvalidTrajectory,
    NonIncreasingTime,
)
from handqp.rrc.goal_space import ARENA_RADIUS as ARENA_RADIUS
from handqp.rrc.goal_space import GOAL_RADIUS as GOAL_RADIUS
from handqp.rrc.goal_space import GOAL_TOLERANCE as GOAL_TOLERANCE
from handqp.rrc.goal_space import GOAL_Z_MAX as GOAL_Z_MAX
from handqp.rrc.goal_space import GOAL_Z_MIN as GOAL_Z_MIN
from handqp.rrc.goal_space import check_goals_in_goal_space, check_rng, sample_goal

__all__ = [
    "EPISODE_LENGTH",
    "FIRST_GOAL_DURATION",
    "GOAL_DURATION",
    "Trajectory",
    "sample_trajectory",
]

EPISODE_LENGTH: int = 120_000
"""Length of one episode [steps] (2 min at 1 kHz)."""

FIRST_GOAL_DURATION: int = 30_000
"""How long the first goal is active [steps]."""

GOAL_DURATION: int = 10_000
"""How long each later goal is active [steps]."""

_INT64_MAX = np.iinfo(np.int64).max


def _as_steps(values: Any, what: str, error: type[HandQPError]) -> np.ndarray:
    """Convert ``values`` to an int64 array of non-negative whole step numbers.

    Integer arrays and float arrays with whole, finite values are accepted; anything
    else raises ``error`` with a message naming ``what`` and the first bad index.
    """
    try:
        array = np.asarray(values)
    except (TypeError, ValueError) as exc:
        raise error(f"{what} must be an array of integers [steps]; got {values!r}") from exc
    if array.dtype.kind not in "iuf":
        raise error(f"{what} must be integers [steps]; got dtype {array.dtype} from {values!r}")
    flat = array.reshape(-1)
    if array.dtype.kind == "f":
        finite = np.isfinite(flat)
        if not finite.all():
            i = int(np.argmin(finite))
            raise error(
                f"{what}: entry {i} is {flat[i]}; steps must be finite non-negative integers"
            )
        whole = flat == np.round(flat)
        if not whole.all():
            i = int(np.argmin(whole))
            raise error(
                f"{what}: entry {i} is {flat[i]}, not a whole number; "
                "steps must be non-negative integers"
            )
    negative = flat < 0
    if negative.any():
        i = int(np.argmax(negative))
        raise error(f"{what}: entry {i} is {flat[i]}; steps must be non-negative integers")
    if array.dtype.kind == "f":
        too_big = flat >= 2.0**63
    elif array.dtype.kind == "u":
        too_big = flat > np.uint64(_INT64_MAX)
    else:
        too_big = np.zeros(flat.shape, dtype=bool)
    if too_big.any():
        i = int(np.argmax(too_big))
        raise error(f"{what}: entry {i} is {flat[i]}; steps must be at most {_INT64_MAX}")
    return array.astype(np.int64)


@dataclass(frozen=True, eq=False)
class Trajectory:
    """An immutable, validated RRC 2021 goal trajectory.

    Attributes:
        start_steps: first step at which each goal is active, int64 shape (n,)
            [steps], strictly increasing and starting at 0.
        goals: goal position of the cube centre for each waypoint, float64 shape
            (n, 3) [m], inside the goal space.

    Both arrays are copies of the inputs and read-only. Building a trajectory that
    breaks a rule raises a subclass of :class:`~handqp.errors.InvalidTrajectory`.
    """

    start_steps: np.ndarray
    goals: np.ndarray

    def __post_init__(self) -> None:
        """Convert, validate and freeze the arrays."""
        steps = _as_steps(self.start_steps, "start_steps", InvalidTrajectory)
        try:
            goals = np.asarray(self.goals)
        except (TypeError, ValueError) as exc:
            raise InvalidTrajectory(
                f"goals must be an (n, 3) array of numbers [m]; got {self.goals!r}"
            ) from exc
        if steps.size == 0 and goals.size == 0:
            raise EmptyTrajectory(
                "the trajectory has no waypoint; it needs at least one, starting at step 0"
            )
        if steps.ndim != 1:
            raise InvalidTrajectory(f"start_steps must have shape (n,); got shape {steps.shape}")
        n = steps.shape[0]
        if goals.dtype.kind not in "iuf":
            raise InvalidTrajectory(
                f"goals must be numbers [m]; got dtype {goals.dtype} from {self.goals!r}"
            )
        if goals.shape != (n, 3):
            raise InvalidTrajectory(
                f"goals must have shape (n, 3) = ({n}, 3) to match start_steps; "
                f"got shape {goals.shape}"
            )
        goals = goals.astype(np.float64)
        finite = np.isfinite(goals).all(axis=1)
        if not finite.all():
            i = int(np.argmin(finite))
            raise InvalidTrajectory(
                f"goal {i} is {goals[i].tolist()}, which is not finite; "
                "goal coordinates must be finite numbers [m]"
            )
        if steps[0] != 0:
            raise FirstTimeNotZero(
                f"the first waypoint starts at step {int(steps[0])}; it must start at step 0"
            )
        increasing = np.diff(steps) > 0
        if not increasing.all():
            i = int(np.argmin(increasing)) + 1
            raise NonIncreasingTime(
                f"waypoint {i} starts at step {int(steps[i])}, not after waypoint {i - 1} "
                f"(step {int(steps[i - 1])}); start steps must be strictly increasing"
            )
        check_goals_in_goal_space(goals)
        steps = steps.copy()
        steps.setflags(write=False)
        goals.setflags(write=False)
        object.__setattr__(self, "start_steps", steps)
        object.__setattr__(self, "goals", goals)

    def __len__(self) -> int:
        """Number of waypoints."""
        return int(self.start_steps.shape[0])

    def __eq__(self, other: object) -> bool:
        """Two trajectories are equal when their start steps and goals are equal."""
        if not isinstance(other, Trajectory):
            return NotImplemented
        return np.array_equal(self.start_steps, other.start_steps) and np.array_equal(
            self.goals, other.goals
        )

    def __hash__(self) -> int:
        """Hash of the array contents (the arrays are read-only)."""
        return hash((self.start_steps.tobytes(), self.goals.tobytes()))

    def __repr__(self) -> str:
        """Short description: waypoint count and start steps."""
        return f"Trajectory(n={len(self)}, start_steps={self.start_steps.tolist()})"

    def active_index(self, step: int) -> int:
        """Index of the waypoint whose goal is active at ``step`` [steps].

        Goal ``i`` is active for ``start_steps[i] <= step < start_steps[i + 1]``; the
        last goal stays active for every later step. ``step`` must be a non-negative
        integer, else :class:`~handqp.errors.InvalidInput` is raised.
        """
        if isinstance(step, bool) or not isinstance(step, (numbers.Real, np.ndarray)):
            raise InvalidInput(f"step must be a non-negative integer [steps]; got {step!r}")
        value = _as_steps(step, "step", InvalidInput)
        if value.ndim != 0:
            raise InvalidInput(
                f"step must be a single integer [steps]; got shape {value.shape}; "
                "use goals_for_steps for arrays"
            )
        return int(np.searchsorted(self.start_steps, value, side="right")) - 1

    def goal_at(self, step: int) -> np.ndarray:
        """Goal position active at ``step`` [steps], a new array of shape (3,) [m]."""
        return self.goals[self.active_index(step)].copy()

    def goals_for_steps(self, steps: np.ndarray) -> np.ndarray:
        """Goal positions active at each of ``steps``, shape (k, 3) [m].

        ``steps`` is a 1-D array of non-negative integer steps, in any order; the
        result is a new array with one row per entry.
        """
        values = _as_steps(steps, "steps", InvalidInput)
        if values.ndim != 1:
            raise InvalidInput(f"steps must have shape (k,); got shape {values.shape}")
        index = np.searchsorted(self.start_steps, values, side="right") - 1
        return self.goals[index]

    def to_list(self) -> list[list[Any]]:
        """The trajectory in RRC JSON form: ``[[t, [x, y, z]], ...]`` (steps, [m])."""
        return [
            [int(t), [float(c) for c in goal]]
            for t, goal in zip(self.start_steps, self.goals, strict=True)
        ]

    @classmethod
    def from_list(cls, data: Sequence[Any]) -> Trajectory:
        """Build a trajectory from RRC JSON form ``[[t, [x, y, z]], ...]``.

        ``t`` is a step [steps] and ``x, y, z`` a goal [m]. A malformed entry raises
        :class:`~handqp.errors.InvalidTrajectory` naming its index; the result is
        then validated like any other trajectory.
        """
        if isinstance(data, (str, bytes)) or not isinstance(data, Sequence):
            raise InvalidTrajectory(
                f"a trajectory must be a list of [t, [x, y, z]] entries; got {type(data).__name__}"
            )
        steps: list[Any] = []
        goals: list[list[Any]] = []
        for i, entry in enumerate(data):
            if (
                isinstance(entry, (str, bytes))
                or not isinstance(entry, Sequence)
                or len(entry) != 2
            ):
                raise InvalidTrajectory(
                    f"entry {i} is {entry!r}; each entry must be [t, [x, y, z]]"
                )
            t, goal = entry
            if isinstance(t, bool) or not isinstance(t, numbers.Real):
                raise InvalidTrajectory(
                    f"entry {i} has start step {t!r}; it must be a non-negative integer [steps]"
                )
            if (
                isinstance(goal, (str, bytes))
                or not isinstance(goal, (Sequence, np.ndarray))
                or len(goal) != 3
                or any(isinstance(c, bool) or not isinstance(c, numbers.Real) for c in goal)
            ):
                raise InvalidTrajectory(
                    f"entry {i} has goal {goal!r}; it must be three numbers [x, y, z] [m]"
                )
            steps.append(t)
            goals.append(list(goal))
        if not steps:
            raise EmptyTrajectory(
                "the trajectory has no waypoint; it needs at least one, starting at step 0"
            )
        return cls(start_steps=np.asarray(steps), goals=np.asarray(goals, dtype=np.float64))

    def save_json(self, path: str | os.PathLike[str]) -> None:
        """Write the trajectory to ``path`` as RRC JSON (see :meth:`to_list`).

        A file that cannot be written raises :class:`~handqp.errors.InvalidInput`.
        """
        try:
            with open(path, "w", encoding="utf-8") as f:
                json.dump(self.to_list(), f)
                f.write("\n")
        except OSError as exc:
            raise InvalidInput(f"cannot write trajectory to {os.fspath(path)!r}: {exc}") from exc

    @classmethod
    def load_json(cls, path: str | os.PathLike[str]) -> Trajectory:
        """Read and validate an RRC JSON trajectory file.

        A missing or unreadable file, bad JSON or a trajectory that breaks a rule
        raises :class:`~handqp.errors.InvalidTrajectory` (or its subclass for that
        rule) with the path in the message.
        """
        name = os.fspath(path)
        try:
            with open(path, encoding="utf-8") as f:
                data = json.load(f)
        except OSError as exc:
            raise InvalidTrajectory(f"cannot read trajectory file {name!r}: {exc}") from exc
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise InvalidTrajectory(
                f"trajectory file {name!r} is not valid JSON ({exc}); "
                "expected a list of [t, [x, y, z]]"
            ) from exc
        try:
            return cls.from_list(data)
        except InvalidTrajectory as exc:
            raise type(exc)(f"{name!r}: {exc}") from exc


def _check_duration(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value <= 0:
        raise InvalidInput(f"{name} must be a positive integer [steps]; got {value!r}")
    return int(value)


def sample_trajectory(
    rng: np.random.Generator,
    episode_length: int = EPISODE_LENGTH,
    first_duration: int = FIRST_GOAL_DURATION,
    goal_duration: int = GOAL_DURATION,
) -> Trajectory:
    """Sample a random RRC 2021 goal trajectory.

    The first goal starts at step 0, the second at ``first_duration`` [steps], and
    one more every ``goal_duration`` [steps] while its start is before
    ``episode_length`` [steps]. With the defaults: 10 goals at 0, 30 000, 40 000,
    ..., 110 000. Goals come from :func:`~handqp.rrc.goal_space.sample_goal`, so the
    same seed gives the same trajectory. Durations must be positive integers and ``rng``
    a :class:`numpy.random.Generator`, else :class:`~handqp.errors.InvalidInput`.
    """
    check_rng(rng)
    episode_length = _check_duration(episode_length, "episode_length")
    first_duration = _check_duration(first_duration, "first_duration")
    goal_duration = _check_duration(goal_duration, "goal_duration")
    starts = [0, *range(first_duration, episode_length, goal_duration)]
    goals = [sample_goal(rng) for _ in starts]
    return Trajectory(start_steps=np.array(starts, dtype=np.int64), goals=np.array(goals))
