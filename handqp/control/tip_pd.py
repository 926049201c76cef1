"""TipPD: the fingertip-position law of the approach phases (GoToInit, Align, Lower, Into).

.. math::

    F_i = k_p (x_i - p_i) + k_i \\sum (x_i - p_i) - k_d v_i

with the gain schedule of :func:`~handqp.control.pid.schedule_step`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from handqp.checks import check_nonnegative
from handqp.control.pid import _as_points, _check_schedule, schedule_step
from handqp.errors import InvalidInput
from handqp.linalg import norm as _norm

__all__ = [
    "SEED_SIM_ALIGN_GAINS",
    "SEED_SIM_GOTO_INIT_GAINS",
    "SEED_SIM_INTO_GAINS",
    "SEED_SIM_LOWER_GAINS",
    "TipGains",
    "TipPD",
]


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
            check_nonnegative(name, getattr(self, name))
        _check_schedule(self.gain_factor, self.gain_interval, self.max_gain_increases)


SEED_SIM_GOTO_INIT_GAINS = TipGains(k_p=0.5)
"""Seed GoToInitState in simulation: k_p 0.5, no schedule (the seed skips it in sim)."""

SEED_SIM_ALIGN_GAINS = TipGains(k_p=0.5)
"""Seed AlignState in simulation: k_p 0.5, no schedule."""

SEED_SIM_LOWER_GAINS = TipGains(k_p=0.8, k_i=0.001, integral_window=0.1)
"""Seed LowerState in simulation: k_p 0.8 plus 0.001 times the windowed error sum."""

SEED_SIM_INTO_GAINS = TipGains(k_p=0.7, gain_factor=1.2, gain_interval=100, max_gain_increases=20)
"""Seed IntoState: k_p 0.7, times 1.2 every 100 steps, at most 20 times."""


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
        # k_p, calls and increases of the gain schedule (schedule_step's)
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
        return self.law(tips, goal, tip_velocities)

    def law(
        self, tips: np.ndarray, goal: np.ndarray, tip_velocities: np.ndarray | None
    ) -> np.ndarray:
        """:meth:`command` for inputs the caller has checked: finite (m, 3) float
        arrays (``tip_velocities`` read only when k_d > 0)."""
        g = self.gains
        schedule_step(self._schedule, g.gain_factor, g.gain_interval, g.max_gain_increases, False)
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
