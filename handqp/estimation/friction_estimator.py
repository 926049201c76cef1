r"""FrictionEstimator: the friction coefficient a grasp plans with, learnt from slips.

The plan's friction pyramids take a coefficient :math:`\hat\mu` (the model's, the
official tip-cube 0.5, to start). A slip sign of the held grasp
(:class:`~handqp.control.slip.SlipGuard`) shows the real coefficient is lower: the
estimate falls to what the measured forces used when the grasp slid (a sliding
contact's force lies on its cone, so its
:func:`~handqp.control.force_closure.friction_usage` is the real mu), but by no more
than the factor ``decrease`` at one sign; without measured forces it falls by that
factor. It never falls below ``floor``. While the grasp sticks, it recovers towards
the model's value with time constant ``recovery_time``, so one slip in a world that
matches the model costs a little margin for a while, not for the rest of the episode.

The model's coefficient can also be too low: a heavy cube on grippy tips asks for
more tangential force than the model's cone lets the plan take under the torque
limits, and the grasp holds the cube on the table for good. While the hand is
*starved* (the carry asks to lift, the cube stays down and the tips deliver less than
the plan's weight, see :attr:`MassEstimator.starved
<handqp.estimation.MassEstimator.starved>`) and the grasp does not drift (the caller's
judgement: a force on the edge of the planned cone without drift is a contact that
holds steeper than the estimate), the estimate rises towards ``ceiling``
times the model's value with time constant ``probe_time``. A slip sign above the
model's value ends the probe: the coefficient it slipped at, times ``decrease`` (but
not below the model's value), becomes the ceiling of later probes in the episode, and
the estimate falls as above.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from handqp.checks import check_nonnegative
from handqp.errors import InvalidInput

__all__ = ["DEFAULT_FRICTION_ESTIMATION", "FrictionEstimator", "FrictionSettings"]


@dataclass(frozen=True)
class FrictionSettings:
    """Settings of :class:`FrictionEstimator` (see the module).

    Attributes:
        decrease: factor on the estimate at a slip sign, in (0, 1].
        floor: lowest estimate.
        recovery_time: time constant of the recovery while sticking [s].
        ceiling: highest estimate of a probe, as a factor on the model's value
            (1: never above the model's value).
        probe_time: time constant of the rise while starved [s].
    """

    decrease: float = 0.8
    floor: float = 0.15
    recovery_time: float = 20.0
    ceiling: float = 2.0
    probe_time: float = 2.0

    def __post_init__(self) -> None:
        for item in fields(self):
            check_nonnegative(f"FrictionSettings.{item.name}", getattr(self, item.name))
        if (
            not 0 < self.decrease <= 1
            or self.floor <= 0
            or self.recovery_time <= 0
            or self.ceiling < 1
            or self.probe_time <= 0
        ):
            raise InvalidInput(
                "FrictionSettings needs 0 < decrease <= 1, floor > 0, recovery_time > 0, "
                f"ceiling >= 1 and probe_time > 0, got {self.decrease}, {self.floor}, "
                f"{self.recovery_time}, {self.ceiling}, {self.probe_time}"
            )


DEFAULT_FRICTION_ESTIMATION = FrictionSettings()
"""The default :class:`FrictionSettings` (frozen, shared)."""


class FrictionEstimator:
    """The planning friction coefficient (see the module).

    Args:
        model_friction: the model's coefficient, the estimate's start.
        settings: its settings.

    Attributes:
        friction: the estimate.
        slips: slip signs seen since :meth:`reset`.
        probe_ceiling: the highest estimate a probe may still reach.
    """

    def __init__(self, model_friction: float, settings: FrictionSettings | None = None) -> None:
        if not (math.isfinite(model_friction) and model_friction > 0):
            raise InvalidInput(f"model_friction must be finite and > 0, got {model_friction!r}")
        self.model_friction = float(model_friction)
        self.settings = FrictionSettings() if settings is None else settings
        if not isinstance(self.settings, FrictionSettings):
            raise InvalidInput(f"settings must be FrictionSettings, got {settings!r}")
        self.reset()

    def reset(self) -> None:
        """A new episode: the model's coefficient."""
        self.friction = self.model_friction
        self.slips = 0
        self.probe_ceiling = self.settings.ceiling * self.model_friction
        self._t: float | None = None

    def slipped(self, usage: float = math.inf) -> float:
        """A slip sign, with the friction usage the measured forces showed (inf: not
        measured). Returns :attr:`friction`."""
        cfg = self.settings
        if self.friction > self.model_friction:  # a probe went too far
            self.probe_ceiling = max(self.model_friction, self.friction * cfg.decrease)
        lower = self.friction * cfg.decrease
        if math.isfinite(usage) and usage > 0:
            lower = max(lower, usage)
        self.friction = max(cfg.floor, min(self.friction, lower))
        self.slips += 1
        return self.friction

    def update(self, t: float, sticking: bool, starved: bool = False) -> float:
        """A held step at time t [s]: while ``starved`` (the hand cannot lift and the
        grasp does not drift) the estimate rises, else while ``sticking`` (no slip
        sign) it recovers (see the module). Returns :attr:`friction`."""
        dt = 0.0 if self._t is None else max(t - self._t, 0.0)
        self._t = t
        cfg = self.settings
        if starved and self.friction < self.probe_ceiling:
            target, time_constant = self.probe_ceiling, cfg.probe_time
        elif sticking and self.friction < self.model_friction:
            target, time_constant = self.model_friction, cfg.recovery_time
        else:
            return self.friction
        self.friction = target - (target - self.friction) * math.exp(-dt / time_constant)
        return self.friction
