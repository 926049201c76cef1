r"""SlipGuard: a held grasp's slip, detected and answered.

Under the official friction (tip-cube 0.5) the tips creep along the faces under
tangential load, and the drop check (tip centroid 7 cm, Frobenius 0.10) misses a slide
of several centimetres. Two signs reveal it earlier:

- **drift**: the cube's displacement within the finger formation since the grasp
  closed, from the delivered (late) camera pose
  (:attr:`~handqp.control.cube_estimator.CubeEstimator.slip`), grown by more than
  ``drift_tolerance`` since the last sign (a grasp that shifted once and holds again
  gives one sign, a creeping one a sign per ``drift_tolerance``);
- **friction usage**: the measured tip forces (where force vectors are measured) on
  the cone, :func:`~handqp.control.force_closure.friction_usage` of at least ``usage``
  times mu on ``usage_steps`` held steps in a row (a sliding contact's force lies on
  the cone; a sticking one, as the QP plans it, inside).

A step with either sign starts (or extends) a slip episode of ``hold_time``. During it
the carry asks every finger for ``squeeze_factor`` times its squeeze (the whole-hand QP
gives what the torque limits allow) and scales its speed and acceleration caps by
``slowdown``. A drift beyond ``regrasp_drift`` ends the grasp for a fresh one
(:meth:`~handqp.control.state_machine.GraspStateMachine.release`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from handqp.checks import check_nonnegative
from handqp.control.force_closure import friction_usage
from handqp.errors import InvalidInput
from handqp.rrc.world import TIP_CUBE_FRICTION

__all__ = ["DEFAULT_SLIP", "SlipGuard", "SlipSettings"]


@dataclass(frozen=True)
class SlipSettings:
    """Thresholds and answers of :class:`SlipGuard` (see the module).

    Attributes:
        drift_tolerance: a drift grown by more than this since the last sign is a
            slip [m].
        regrasp_drift: a drift above this ends the grasp [m] (inf: never).
        usage: fraction of mu at which a finger's measured force counts as sliding.
        usage_steps: held steps in a row at that usage that make a slip.
        friction: mu of the tip-cube contact (official: 0.5).
        f_min: normal force [N] below which a finger's usage is not read (a finger
            lifting off is the drop check's business).
        squeeze_factor: factor on the squeeze during a slip episode.
        slowdown: factor on the carry's speed and acceleration caps during it.
        hold_time: how long a slip episode lasts after its last sign [s].
    """

    drift_tolerance: float = 0.01
    regrasp_drift: float = 0.03
    usage: float = 0.98
    usage_steps: int = 20
    friction: float = TIP_CUBE_FRICTION
    f_min: float = 0.15
    squeeze_factor: float = 2.0
    slowdown: float = 0.5
    hold_time: float = 1.0

    def __post_init__(self) -> None:
        for item in fields(self):
            name, value = f"SlipSettings.{item.name}", getattr(self, item.name)
            if isinstance(value, bool):
                raise InvalidInput(f"{name} must be a number, got {value!r}")
            if not (item.name == "regrasp_drift" and value == math.inf):  # inf: never
                check_nonnegative(name, value)
        if self.regrasp_drift < self.drift_tolerance:
            raise InvalidInput(
                f"SlipSettings.regrasp_drift ({self.regrasp_drift}) must be at least "
                f"drift_tolerance ({self.drift_tolerance})"
            )
        if self.friction <= 0 or self.slowdown > 1:
            raise InvalidInput(
                f"SlipSettings needs friction > 0 and slowdown <= 1, got {self.friction}, "
                f"{self.slowdown}"
            )


DEFAULT_SLIP = SlipSettings()
"""The default :class:`SlipSettings` (frozen, shared)."""


class SlipGuard:
    """Slip detection and answer for one held grasp at a time (see the module).

    Args:
        settings: the thresholds and answers.

    Attributes:
        slips: slip episodes started since :meth:`reset`.
        releases: grasps ended for a regrasp since :meth:`reset`.
        active: a slip episode is running.
        drift_signs: drift signs since :meth:`reset` (one per ``drift_tolerance`` of
            drift, within an episode too).
        drifting: a drift sign came within the last ``hold_time`` (the grasp slides;
            a friction-usage sign alone may be a contact that holds steeper than mu).
        release: the drift asks to end the grasp (read and cleared by the outer loop).
    """

    def __init__(self, settings: SlipSettings | None = None) -> None:
        self.settings = SlipSettings() if settings is None else settings
        if not isinstance(self.settings, SlipSettings):
            raise InvalidInput(f"settings must be SlipSettings, got {settings!r}")
        self.reset()

    def reset(self) -> None:
        """Start an episode."""
        self.slips = 0
        self.releases = 0
        self.drift_signs = 0
        self.release = False
        self.grasp_ended()

    def grasp_ended(self) -> None:
        """The grasp is no longer held: forget its slip episode."""
        self.active = False
        self.drifting = False
        self._until = -math.inf
        self._drift_until = -math.inf
        self._usage_run = 0
        self._anchor = 0.0  # the drift at the last sign

    def update(
        self,
        t: float,
        drift: float,
        tip_forces: np.ndarray | None,
        normals: np.ndarray,
        friction: float | None = None,
    ) -> None:
        """One held step at time t [s], with the drift [m], the measured tip forces
        (m, 3) [N] or None, the grasp's inward unit normals (m, 3), and the friction
        coefficient the usage is read against (None: ``settings.friction``)."""
        cfg = self.settings
        mu = cfg.friction if friction is None else friction
        sliding = False
        if tip_forces is not None:
            usage = friction_usage(tip_forces, normals, cfg.f_min)
            at_edge = cfg.usage * mu <= usage < np.inf
            self._usage_run = self._usage_run + 1 if at_edge else 0
            sliding = self._usage_run >= cfg.usage_steps
        drifted = drift - self._anchor > cfg.drift_tolerance
        if drifted:
            self.drift_signs += 1
            self._drift_until = t + cfg.hold_time
        if sliding or drifted:
            if not self.active:
                self.slips += 1
            self._until = t + cfg.hold_time
            self._anchor = max(self._anchor, drift)
        self.active = t <= self._until
        self.drifting = t <= self._drift_until
        if drift > cfg.regrasp_drift:
            self.release = True
            self.releases += 1
            self.grasp_ended()

    def squeeze(self, squeeze: float) -> float:
        """The squeeze to ask for [N]: ``squeeze`` times the factor during a slip."""
        return squeeze * self.settings.squeeze_factor if self.active else squeeze

    def cap_scale(self) -> float:
        """The factor on the carry's speed and acceleration caps."""
        return self.settings.slowdown if self.active else 1.0
