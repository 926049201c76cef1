"""The seed's Cartesian PID on the cube position (the law of the MoveToGoal phase).

:class:`CubePID` is the seed's MoveToGoal law. For fingers i = 1..m, with c the cube
centre, p_i the fingertip positions, s the sub-goal and e = s - c (the same error for
every finger):

.. math::

    n = \\frac{[c - p_1; \\dots; c - p_m]}{\\lVert [c - p_1; \\dots; c - p_m] \\rVert},
    \\qquad
    F_i = k_{into} n_i + k_p e + k_i \\sum e + k_d \\dot e

``n`` is normalised jointly (one norm over the stacked vector of all fingers), so the
squeeze is split over the fingers. The integral accumulates only while
``||e|| < integral_window``; the integral and the gains reset when the goal moves by
more than ``reset_distance``; k_p grows by ``gain_factor`` every ``gain_interval``
steps, at most ``max_gain_increases`` times, and is capped at ``k_p_max``.

The law is the compiled :func:`pid_command` on CubePID's state array; the approach
phases' law is :class:`~handqp.control.tip_pd.TipPD`.

The outputs are Cartesian commands for the inner map (see
:class:`~handqp.control.command.CartesianCommand`): the seed maps them through a damped
pseudo-inverse, so they behave like scaled tip displacements rather than newtons.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from handqp.checks import check_nonnegative
from handqp.compiled import kernel
from handqp.control.vectors import moved_from
from handqp.errors import InvalidInput

__all__ = ["SEED_SIM_GAINS", "CubePID", "PIDGains", "pid_command", "schedule_step"]


# the layouts of CubePID's gains (read only; the field order of PIDGains) and state
# (updated in place) arrays
GAIN_K_P = 0
GAIN_K_INTO = 1
GAIN_K_I = 2
GAIN_K_D = 3
GAIN_INTEGRAL_WINDOW = 4
GAIN_RESET_DISTANCE = 5
GAIN_FACTOR = 6
GAIN_INTERVAL = 7
GAIN_MAX_INCREASES = 8
GAIN_K_P_MAX = 9
GAIN_SETTLE_TOLERANCE = 10
GAIN_SETTLE_STEPS = 11
GAIN_SIZE = 12

PID_K_P = 0  # the scheduled gain (before the cap); these three are schedule_step's
PID_CALLS = 1  # schedule calls since the last reset
PID_INCREASES = 2  # gain increases since the last reset
PID_SETTLED = 3  # steps within settle_tolerance
PID_ERROR_SUM = 4  # 3 entries: the windowed sum of e
PID_LAST_ERROR = 7  # 3 entries: e of the last step
PID_HAS_LAST_ERROR = 10
PID_LAST_T = 11  # time of the last step with k_d > 0 (NaN: none yet)
PID_GOAL = 12  # 3 entries: the task goal the gains were reset for
PID_HAS_GOAL = 15
PID_SIZE = 16


@kernel
def schedule_step(
    state: np.ndarray, factor: float, interval: float, max_increases: float, frozen: bool
) -> None:
    """The gain schedule of the PID laws (CubePID and TipPD): one call counted in
    ``state[1]``; unless ``frozen`` or ``state[2]`` (the increases) reached
    ``max_increases``, the gain ``state[0]`` is multiplied by ``factor`` every
    ``interval`` calls."""
    state[1] += 1.0
    if not frozen and state[2] < max_increases:
        if int(state[1]) % int(interval) == 0:
            state[0] *= factor
            state[2] += 1.0


@kernel
def _reset_pid(gains: np.ndarray, state: np.ndarray) -> None:
    """Gains, integral, derivative memory and settle count back to their start (the
    stored goal stays)."""
    state[PID_K_P] = gains[GAIN_K_P]
    state[PID_CALLS] = 0.0
    state[PID_INCREASES] = 0.0
    state[PID_SETTLED] = 0.0
    state[PID_ERROR_SUM : PID_ERROR_SUM + 3] = 0.0
    state[PID_LAST_ERROR : PID_LAST_ERROR + 3] = 0.0
    state[PID_HAS_LAST_ERROR] = 0.0
    state[PID_LAST_T] = np.nan


@kernel
def pid_command(
    gains: np.ndarray,
    state: np.ndarray,
    tips: np.ndarray,
    cube: np.ndarray,
    subgoal: np.ndarray,
    goal: np.ndarray,
    t: float,
    out: np.ndarray,
) -> None:
    """The seed's cube PID (see :class:`~handqp.control.pid.CubePID`) into ``out`` (m, 3).

    In the seed's order: the gain schedule steps (frozen once settled), the gain is
    capped, a goal that moved by more than reset_distance resets gains and integral;
    then F_i = k_into n_i + k_p e + k_i sum(e) + k_d de/dt with n the jointly
    normalised tip-to-centre vectors and e = subgoal - cube. ``t`` [s] is used only
    when k_d > 0 (the caller checks it is finite then).
    """
    schedule_step(
        state,
        gains[GAIN_FACTOR],
        gains[GAIN_INTERVAL],
        gains[GAIN_MAX_INCREASES],
        state[PID_SETTLED] > gains[GAIN_SETTLE_STEPS],
    )
    state[PID_K_P] = min(state[PID_K_P], gains[GAIN_K_P_MAX])
    if state[PID_HAS_GOAL] == 0.0:
        state[PID_GOAL : PID_GOAL + 3] = goal
        state[PID_HAS_GOAL] = 1.0
    elif moved_from(goal, state, PID_GOAL, gains[GAIN_RESET_DISTANCE]):
        state[PID_GOAL : PID_GOAL + 3] = goal
        _reset_pid(gains, state)

    m = tips.shape[0]
    total = 0.0
    for i in range(m):
        for j in range(3):
            d = cube[j] - tips[i, j]
            out[i, j] = d
            total += d * d
    norm = np.sqrt(total)
    k_into = gains[GAIN_K_INTO]

    e0, e1, e2 = subgoal[0] - cube[0], subgoal[1] - cube[1], subgoal[2] - cube[2]
    error_norm = np.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
    s = PID_ERROR_SUM
    if error_norm < gains[GAIN_INTEGRAL_WINDOW]:
        state[s] += e0
        state[s + 1] += e1
        state[s + 2] += e2
    if error_norm < gains[GAIN_SETTLE_TOLERANCE]:
        state[PID_SETTLED] += 1.0
    elif state[PID_SETTLED] > gains[GAIN_SETTLE_STEPS]:
        state[PID_SETTLED] = 0.0

    k_p, k_i, k_d = state[PID_K_P], gains[GAIN_K_I], gains[GAIN_K_D]
    l0 = k_p * e0 + k_i * state[s]
    l1 = k_p * e1 + k_i * state[s + 1]
    l2 = k_p * e2 + k_i * state[s + 2]
    if k_d > 0:
        last, last_t = PID_LAST_ERROR, state[PID_LAST_T]
        if state[PID_HAS_LAST_ERROR] != 0.0 and last_t == last_t and t > last_t:
            dt = t - last_t
            l0 += k_d * ((e0 - state[last]) / dt)
            l1 += k_d * ((e1 - state[last + 1]) / dt)
            l2 += k_d * ((e2 - state[last + 2]) / dt)
        state[PID_LAST_T] = t
    state[PID_LAST_ERROR] = e0
    state[PID_LAST_ERROR + 1] = e1
    state[PID_LAST_ERROR + 2] = e2
    state[PID_HAS_LAST_ERROR] = 1.0
    for i in range(m):
        if norm > 0:
            out[i, 0] = k_into * (out[i, 0] / norm) + l0
            out[i, 1] = k_into * (out[i, 1] / norm) + l1
            out[i, 2] = k_into * (out[i, 2] / norm) + l2
        else:
            out[i, 0], out[i, 1], out[i, 2] = l0, l1, l2


def _check_schedule(factor: float, interval: int, max_increases: int) -> None:
    if not isinstance(factor, (int, float)) or not math.isfinite(factor) or factor <= 0:
        raise InvalidInput(f"gain_factor must be a finite number > 0, got {factor!r}")
    if not isinstance(interval, int) or interval < 1:
        raise InvalidInput(f"gain_interval must be an int >= 1 [steps], got {interval!r}")
    if not isinstance(max_increases, int) or max_increases < 0:
        raise InvalidInput(f"max_gain_increases must be an int >= 0, got {max_increases!r}")


@dataclass(frozen=True)
class PIDGains:
    """Gains of :class:`CubePID` (the seed's MoveToGoal controller).

    Attributes:
        k_p: initial proportional gain on the cube position error [1/m units of F].
        k_into: gain of the jointly normalised squeeze direction.
        k_i: integral gain (per-step sum, not time integral).
        k_d: derivative gain on de/dt [s]; 0 in the seed.
        integral_window: the error is summed only while ``||e|| <`` this [m].
        reset_distance: a goal move larger than this resets gains and integral [m].
        gain_factor: k_p is multiplied by this every ``gain_interval`` steps.
        gain_interval: steps between gain increases.
        max_gain_increases: at most this many increases after a reset.
        k_p_max: cap on k_p.
        settle_tolerance: ``||e||`` below this counts as "at the goal" [m].
        settle_steps: after more than this many steps at the goal the gain schedule
            freezes, until the error leaves the tolerance again (seed's success logic).
    """

    k_p: float = 0.5
    k_into: float = 0.18
    k_i: float = 0.002
    k_d: float = 0.0
    integral_window: float = 0.1
    reset_distance: float = 0.01
    gain_factor: float = 1.002
    gain_interval: int = 1
    max_gain_increases: int = 2000
    k_p_max: float = 2.0
    settle_tolerance: float = 0.01
    settle_steps: int = 20

    def __post_init__(self) -> None:
        """Validate every gain."""
        for name in (
            "k_p",
            "k_into",
            "k_i",
            "k_d",
            "integral_window",
            "reset_distance",
            "k_p_max",
            "settle_tolerance",
        ):
            check_nonnegative(name, getattr(self, name))
        _check_schedule(self.gain_factor, self.gain_interval, self.max_gain_increases)
        if not isinstance(self.settle_steps, int) or self.settle_steps < 0:
            raise InvalidInput(f"settle_steps must be an int >= 0, got {self.settle_steps!r}")


SEED_SIM_GAINS = PIDGains()
"""The seed's simulation gains for MoveToGoal."""


def _as_points(name: str, value: np.ndarray, m: int | None = None) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.ndim != 2 or array.shape[1] != 3 or (m is not None and array.shape[0] != m):
        want = f"({m}, 3)" if m is not None else "(m, 3)"
        raise InvalidInput(f"{name} must have shape {want} [m], got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise InvalidInput(f"{name} must be finite")
    return array


def _as_vector(name: str, value: np.ndarray) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.shape != (3,) or not np.all(np.isfinite(array)):
        raise InvalidInput(f"{name} must be a finite vector of shape (3,) [m], got {array!r}")
    return array


class CubePID:
    """The seed's Cartesian PID that carries the grasped cube to a sub-goal.

    Args:
        gains: the gains and schedule; :data:`SEED_SIM_GAINS` by default.

    Call :meth:`reset` when a grasp starts, then :meth:`command` once per step. The
    law runs compiled (:func:`~handqp.control.pid_command`) on the state
    kept in one small array.
    """

    def __init__(self, gains: PIDGains = SEED_SIM_GAINS) -> None:
        self.gains = gains
        self._state = np.zeros(PID_SIZE)
        self.reset()

    @property
    def gains(self) -> PIDGains:
        """The gains and schedule (the compiled law reads them packed, as set here)."""
        return self._gain_values

    @gains.setter
    def gains(self, gains: PIDGains) -> None:
        if not isinstance(gains, PIDGains):
            raise InvalidInput(f"gains must be a PIDGains, got {type(gains).__name__}")
        self._gain_values = gains
        self._gains = _gain_array(gains)

    @property
    def k_p(self) -> float:
        """The proportional gain used at the last :meth:`command` (after the cap)."""
        return min(float(self._state[PID_K_P]), self.gains.k_p_max)

    @property
    def error_sum(self) -> np.ndarray:
        """The accumulated position error sum(e), shape (3,) [m]."""
        s = PID_ERROR_SUM
        return self._state[s : s + 3].copy()

    def reset(self) -> None:
        """Forget the goal, the integral, the derivative memory and the gain schedule."""
        self._state[:] = 0.0
        self._state[PID_K_P] = self.gains.k_p
        self._state[PID_LAST_T] = math.nan

    def command(
        self,
        tip_positions: np.ndarray,
        cube_position: np.ndarray,
        subgoal: np.ndarray,
        goal: np.ndarray | None = None,
        t: float | None = None,
    ) -> np.ndarray:
        """Return the Cartesian command F, shape (m, 3).

        Args:
            tip_positions: fingertip positions p_i, shape (m, 3) [m].
            cube_position: cube centre c, shape (3,) [m].
            subgoal: the reference s for the cube centre, shape (3,) [m].
            goal: the active task goal, used only to detect goal changes (a move of
                more than ``reset_distance`` resets gains and integral); defaults to
                ``subgoal``.
            t: time of this step [s], needed only when ``k_d > 0``.
        """
        tips = _as_points("tip_positions", tip_positions)
        cube = _as_vector("cube_position", cube_position)
        sub = _as_vector("subgoal", subgoal)
        task_goal = sub if goal is None else _as_vector("goal", goal)
        return self.law(tips, cube, sub, task_goal, t)

    def law(
        self,
        tips: np.ndarray,
        cube: np.ndarray,
        sub: np.ndarray,
        task_goal: np.ndarray,
        t: float | None,
    ) -> np.ndarray:
        """:meth:`command` for inputs the caller has checked: finite float arrays of
        shapes (m, 3), (3,), (3,), (3,)."""
        if self.gains.k_d > 0:
            if t is None or not math.isfinite(t):
                raise InvalidInput("t [s] is required (finite) when k_d > 0")
        else:
            t = 0.0  # unused without a derivative term
        out = np.empty(tips.shape)
        pid_command(self._gains, self._state, tips, cube, sub, task_goal, t, out)
        return out


def _gain_array(g: PIDGains) -> np.ndarray:
    """The gains in the ``GAIN_*`` layout of :func:`pid_command`: the fields of
    :class:`PIDGains` in their order, as float64, shape (``GAIN_SIZE``,)."""
    return np.array([getattr(g, f.name) for f in fields(g)], dtype=float)
