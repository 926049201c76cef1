"""The seed's Cartesian PID on the cube position, and a fingertip-position PD.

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

:class:`TipPD` is the law of the approach phases (GoToInit, Align, Lower, Into):
``F_i = k_p (target_i - p_i) + k_i sum(target_i - p_i) - k_d v_i``.

The outputs are Cartesian commands for the inner map (see
:class:`~handqp.control.command.CartesianCommand`): the seed maps them through a damped
pseudo-inverse, so they behave like scaled tip displacements rather than newtons.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from handqp.control import move_kernel
from handqp.control.vectors import norm as _norm
from handqp.errors import InvalidInput

__all__ = [
    "SEED_SIM_ALIGN_GAINS",
    "SEED_SIM_GAINS",
    "SEED_SIM_GOTO_INIT_GAINS",
    "SEED_SIM_INTO_GAINS",
    "SEED_SIM_LOWER_GAINS",
    "CubePID",
    "PIDGains",
    "TipGains",
    "TipPD",
]


def _check_nonneg(name: str, value: float) -> None:
    if not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
        raise InvalidInput(f"{name} must be a finite number >= 0, got {value!r}")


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
            _check_nonneg(name, getattr(self, name))
        _check_schedule(self.gain_factor, self.gain_interval, self.max_gain_increases)
        if not isinstance(self.settle_steps, int) or self.settle_steps < 0:
            raise InvalidInput(f"settle_steps must be an int >= 0, got {self.settle_steps!r}")


SEED_SIM_GAINS = PIDGains()
"""The seed's simulation gains for MoveToGoal (DESIGN.md section 6)."""


@dataclass(frozen=True)
class TipGains:
    """Gains of :class:`TipPD`, the fingertip-position law of the approach phases.

    Attributes:
        k_p: initial proportional gain on the tip position error.
        k_i: integral gain (per-step sum of the tip errors).
        integral_window: the error is summed only while the first finger's error norm
            is below this [m] (the seed's Lower state).
        k_d: damping on the tip velocity [s].
        gain_factor: k_p is multiplied by this every ``gain_interval`` steps.
        gain_interval: steps between gain increases.
        max_gain_increases: at most this many increases after a reset.
    """

    k_p: float = 0.5
    k_i: float = 0.0
    integral_window: float = 0.1
    k_d: float = 0.0
    gain_factor: float = 1.0
    gain_interval: int = 1
    max_gain_increases: int = 0

    def __post_init__(self) -> None:
        """Validate every gain."""
        for name in ("k_p", "k_i", "integral_window", "k_d"):
            _check_nonneg(name, getattr(self, name))
        _check_schedule(self.gain_factor, self.gain_interval, self.max_gain_increases)


SEED_SIM_GOTO_INIT_GAINS = TipGains(k_p=0.5)
"""Seed GoToInitState in simulation: k_p 0.5, no schedule (the seed skips it in sim)."""

SEED_SIM_ALIGN_GAINS = TipGains(k_p=0.5)
"""Seed AlignState in simulation: k_p 0.5, no schedule."""

SEED_SIM_LOWER_GAINS = TipGains(k_p=0.8, k_i=0.001, integral_window=0.1)
"""Seed LowerState in simulation: k_p 0.8 plus 0.001 times the windowed error sum."""

SEED_SIM_INTO_GAINS = TipGains(k_p=0.7, gain_factor=1.2, gain_interval=100, max_gain_increases=20)
"""Seed IntoState: k_p 0.7, times 1.2 every 100 steps, at most 20 times."""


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
    law runs compiled (:func:`~handqp.control.move_kernel.pid_command`) on the state
    kept in one small array.
    """

    def __init__(self, gains: PIDGains = SEED_SIM_GAINS) -> None:
        self.gains = gains
        self._state = np.zeros(move_kernel.PID_SIZE)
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
        return min(float(self._state[move_kernel.PID_K_P]), self.gains.k_p_max)

    @property
    def error_sum(self) -> np.ndarray:
        """The accumulated position error sum(e), shape (3,) [m]."""
        s = move_kernel.PID_ERROR_SUM
        return self._state[s : s + 3].copy()

    def reset(self) -> None:
        """Forget the goal, the integral, the derivative memory and the gain schedule."""
        self._state[:] = 0.0
        self._state[move_kernel.PID_K_P] = self.gains.k_p
        self._state[move_kernel.PID_LAST_T] = math.nan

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
        return self._command(tips, cube, sub, task_goal, t)

    def _command(
        self,
        tips: np.ndarray,
        cube: np.ndarray,
        sub: np.ndarray,
        task_goal: np.ndarray,
        t: float | None,
    ) -> np.ndarray:
        """:meth:`command` for checked float arrays (the outer loop's path)."""
        if self.gains.k_d > 0:
            if t is None or not math.isfinite(t):
                raise InvalidInput("t [s] is required (finite) when k_d > 0")
        else:
            t = 0.0  # unused without a derivative term
        out = np.empty(tips.shape)
        move_kernel.pid_command(self._gains, self._state, tips, cube, sub, task_goal, t, out)
        return out


def _gain_array(g: PIDGains) -> np.ndarray:
    """The gains in :mod:`~handqp.control.move_kernel`'s ``GAIN_*`` layout."""
    k = move_kernel
    out = np.zeros(k.GAIN_SIZE)
    out[k.GAIN_K_P] = g.k_p
    out[k.GAIN_K_INTO] = g.k_into
    out[k.GAIN_K_I] = g.k_i
    out[k.GAIN_K_D] = g.k_d
    out[k.GAIN_INTEGRAL_WINDOW] = g.integral_window
    out[k.GAIN_RESET_DISTANCE] = g.reset_distance
    out[k.GAIN_FACTOR] = g.gain_factor
    out[k.GAIN_INTERVAL] = g.gain_interval
    out[k.GAIN_MAX_INCREASES] = g.max_gain_increases
    out[k.GAIN_K_P_MAX] = g.k_p_max
    out[k.GAIN_SETTLE_TOLERANCE] = g.settle_tolerance
    out[k.GAIN_SETTLE_STEPS] = g.settle_steps
    return out


class TipPD:
    """Fingertip-position PD (with an optional windowed integral) for approach phases.

    .. math::

        F_i = k_p (x_i - p_i) + k_i \\sum (x_i - p_i) - k_d v_i

    Args:
        gains: the gains and schedule (see the ``SEED_SIM_*_GAINS`` presets).
    """

    def __init__(self, gains: TipGains) -> None:
        if not isinstance(gains, TipGains):
            raise InvalidInput(f"gains must be a TipGains, got {type(gains).__name__}")
        self.gains = gains
        # k_p, calls and increases of the gain schedule (move_kernel.schedule_step's)
        self._schedule = np.zeros(3)
        self.reset()

    @property
    def k_p(self) -> float:
        """The proportional gain used at the last :meth:`command`."""
        return float(self._schedule[0])

    def reset(self) -> None:
        """Clear the integral and restart the gain schedule."""
        self._schedule[:] = (self.gains.k_p, 0.0, 0.0)
        self._error_sum: np.ndarray | None = None

    def command(
        self,
        tip_positions: np.ndarray,
        targets: np.ndarray,
        tip_velocities: np.ndarray | None = None,
    ) -> np.ndarray:
        """Return F, shape (m, 3), pulling each tip toward its target.

        Args:
            tip_positions: fingertip positions p_i, shape (m, 3) [m].
            targets: tip targets x_i, shape (m, 3) [m].
            tip_velocities: fingertip velocities v_i, shape (m, 3) [m/s]; needed only
                when ``k_d > 0``.
        """
        tips = _as_points("tip_positions", tip_positions)
        goal = _as_points("targets", targets, tips.shape[0])
        if tip_velocities is not None and self.gains.k_d > 0:
            tip_velocities = _as_points("tip_velocities", tip_velocities, tips.shape[0])
        return self._command(tips, goal, tip_velocities)

    def _command(
        self, tips: np.ndarray, goal: np.ndarray, tip_velocities: np.ndarray | None
    ) -> np.ndarray:
        """:meth:`command` for checked (m, 3) float arrays (the outer loop's fast path)."""
        g = self.gains
        move_kernel.schedule_step(
            self._schedule, g.gain_factor, g.gain_interval, g.max_gain_increases, False
        )
        error = goal - tips
        if self._error_sum is None or self._error_sum.shape != error.shape:
            self._error_sum = np.zeros_like(error)
        if g.k_i > 0 and _norm(error[0]) < g.integral_window:
            self._error_sum += error
        force = self.k_p * error + g.k_i * self._error_sum
        if g.k_d > 0:
            if tip_velocities is None:
                raise InvalidInput("tip_velocities [m/s] are required when k_d > 0")
            force -= g.k_d * tip_velocities
        return force
