r"""MassEstimator: the held cube's mass, from the tip forces and the cube's motion.

While a grasp holds the cube off the table, the cube's Newton equation
:math:`m (a - g) = \sum_i f_i` (with :math:`f_i = -` the force on fingertip i, the
measured or estimated tip forces) gives one reading per step,

.. math:: m_k = \frac{(\sum_i f_i) \cdot (a - g)}{\|a - g\|^2},

with a the cube's acceleration, the derivative of its estimated velocity through a
first-order filter of ``acceleration_time_constant`` (no reading while
:math:`\|a - g\|` is below half of g: a falling cube tells nothing). The estimate follows the
readings through a first-order filter of ``time_constant`` and stays within
``bounds`` times the model's mass.

Before the cube has left the table in a grasp, the forces say nothing of its weight
(the table carries the rest). When the carry asks to lift and the cube stays down for
``lift_delay``, the estimate grows at ``growth_rate`` per second (a cube heavier than
the model is lifted by a plan that takes it heavier), up to its bound, until the cube
lifts and the readings take over. It grows only while the tips deliver the support the
plan takes: an upward force on the cube of at least ``delivery`` times the estimate's
weight, :math:`-\sum_i f_{i,z} \ge \rho\, m g`. A hand at its torque limits
delivers less than a heavier plan asks; there the estimate shrinks at the same rate,
down to where the growth started, so that the plan stays where the hand can follow it,
and the hand is *starved*. :attr:`MassEstimator.starved` says so whenever the carry
asks a cube down for ``lift_delay`` to lift, before or after a first lift-off, and the
tips' upward force is below the estimate's weight: the hand does not deliver the lift
the plan asks (the friction estimator reads it as a sign to try a steeper cone).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from handqp.checks import check_nonnegative
from handqp.errors import InvalidInput
from handqp.tasks.object_wrench_task import GRAVITY

__all__ = ["DEFAULT_MASS_ESTIMATION", "MassEstimator", "MassSettings"]


@dataclass(frozen=True)
class MassSettings:
    """Settings of :class:`MassEstimator` (see the module).

    Attributes:
        time_constant: of the estimate's filter [s].
        acceleration_time_constant: of the cube acceleration's filter [s].
        bounds: (low, high) factors on the model's mass the estimate stays within.
        growth_rate: relative growth per second before lift-off [1/s] (0: none).
        lift_delay: how long the cube must stay down under a lifting carry before the
            estimate grows [s].
        delivery: rho, the share of the estimate's weight the tips' upward force must
            reach for the estimate to grow before lift-off (below it, it shrinks).
    """

    time_constant: float = 0.2
    acceleration_time_constant: float = 0.05
    bounds: tuple[float, float] = (0.5, 2.0)
    growth_rate: float = 1.0
    lift_delay: float = 0.3
    delivery: float = 0.9

    def __post_init__(self) -> None:
        for item in fields(self):
            if item.name != "bounds":
                check_nonnegative(f"MassSettings.{item.name}", getattr(self, item.name))
        low, high = self.bounds
        if not (0 < low <= 1 <= high < math.inf):
            raise InvalidInput(
                f"MassSettings.bounds must satisfy 0 < low <= 1 <= high, got {self.bounds}"
            )


MIN_SUPPORT = 0.5 * 9.81
"""Smallest |a - g| a reading is taken at [m/s^2]: a cube falling freely (a = g) is
held by no force, whatever its mass."""

DEFAULT_MASS_ESTIMATION = MassSettings()
"""The default :class:`MassSettings` (frozen, shared)."""


class MassEstimator:
    """The held cube's mass (see the module).

    Args:
        model_mass: the model's cube mass [kg], the estimate's start.
        settings: the filter's settings.

    Attributes:
        mass: the estimate [kg].
        lifted: the cube has left the table in the current grasp.
        starved: at the last update, the carry asked to lift a cube down for
            ``lift_delay`` (before or after a first lift-off) and the tips' upward
            force on it was less than the estimate's weight.
    """

    def __init__(self, model_mass: float, settings: MassSettings | None = None) -> None:
        if not (math.isfinite(model_mass) and model_mass > 0):
            raise InvalidInput(f"model_mass must be finite and > 0 [kg], got {model_mass!r}")
        self.model_mass = float(model_mass)
        self.settings = MassSettings() if settings is None else settings
        if not isinstance(self.settings, MassSettings):
            raise InvalidInput(f"settings must be MassSettings, got {settings!r}")
        low, high = self.settings.bounds
        self._low, self._high = low * self.model_mass, high * self.model_mass
        self.reset()

    def reset(self) -> None:
        """A new episode: the model's mass."""
        self.mass = self.model_mass
        self.grasp_ended()

    def grasp_ended(self) -> None:
        """The grasp is no longer held: the next one starts down, its filters fresh
        (the estimate itself is kept: it is the same cube)."""
        self.lifted = False
        self.starved = False
        self._t: float | None = None
        self._down_since: float | None = None
        self._growth_start: float | None = None  # the estimate when the growth began
        self._velocity: np.ndarray | None = None
        self._acceleration = np.zeros(3)

    def update(
        self,
        t: float,
        forces_on_tips: np.ndarray | None,
        velocity: np.ndarray,
        off_table: bool,
        lifting: bool,
    ) -> float:
        """One held step at time t [s]: the tip forces (m, 3) [N] (None: not measured),
        the cube velocity (3,) [m/s], whether the cube is off the table now (and the
        tips carry all of it: the caller leaves this False while the grasp slides) and
        whether the carry asks it up. Returns :attr:`mass` [kg]."""
        cfg = self.settings
        dt = 0.0 if self._t is None else max(t - self._t, 0.0)
        self._t = t
        if self._velocity is not None and dt > 0:
            raw = (velocity - self._velocity) / dt
            beta = 1.0 - math.exp(-dt / cfg.acceleration_time_constant)
            self._acceleration += beta * (raw - self._acceleration)
        self._velocity = np.array(velocity, dtype=float)
        self.starved = False
        if off_table:
            self.lifted = True
            self._down_since = None
            lever = self._acceleration - GRAVITY
            # near free fall (a close to g) the forces say nothing of the mass
            supported = float(lever @ lever) > MIN_SUPPORT**2
            if supported and forces_on_tips is not None and np.isfinite(forces_on_tips).all():
                total = -np.sum(forces_on_tips, axis=0)
                reading = float(total @ lever) / float(lever @ lever)
                alpha = 1.0 - math.exp(-dt / cfg.time_constant)
                self.mass += alpha * (reading - self.mass)
        elif lifting:
            if self._down_since is None:
                self._down_since = t
            elif t - self._down_since >= cfg.lift_delay:
                support = (
                    math.inf
                    if forces_on_tips is None or not np.isfinite(forces_on_tips).all()
                    else -float(np.sum(forces_on_tips[:, 2]))
                )
                weight = self.mass * float(np.linalg.norm(GRAVITY))
                delivered = support >= cfg.delivery * weight
                self.starved = support < weight
                if not self.lifted:
                    if self._growth_start is None:
                        self._growth_start = self.mass
                    if delivered:
                        self.mass *= 1.0 + cfg.growth_rate * dt
                    else:
                        self.mass = max(
                            self.mass * (1.0 - cfg.growth_rate * dt), self._growth_start
                        )
        else:
            self._down_since = None
        self.mass = min(max(self.mass, self._low), self._high)
        return self.mass
