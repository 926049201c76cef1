"""Perturbation: sim-to-real effects applied inside :class:`~handqp.sim.Simulator`.

What a real TriFingerPro adds to the clean simulation, each one a parameter:

- cube pose from the camera tracker: updated at ``cube_rate_hz`` and held in
  between, ``cube_delay_s`` old when it arrives, with Gaussian position noise and a
  Gaussian rotation-vector orientation noise;
- per episode (drawn at :meth:`Simulator.reset`): cube mass and cube friction,
  uniform in the given ranges;
- torque: an actuator delay of whole control steps, then Gaussian noise, then the
  clip to the torque limits (the applied torque never leaves the limits).

Every draw comes from the ``numpy.random.Generator`` passed to the simulator, in a
fixed order, so an episode is reproducible from its seed.

Defaults and their sources:

- ``cube_rate_hz = 10``: the RRC simulator's camera rate (``camera_rate_fps = 10`` in
  ``trifinger_simulation.TriFingerPlatform``), the rate of the real cameras.
- everything else is our choice: the RRC simulator has no pose noise, no delay and no
  randomisation. ``cube_delay_s = 0.025`` (camera exposure + tracking), position noise
  1 mm, orientation noise 0.02 rad (about 1 degree), mass 94 g +-15 %, friction
  0.7 .. 1.0 (the RRC value 1.0 as the upper end), torque noise 0.005 N m (about
  1.3 % of the 0.396 N m limit), actuator delay 1 control step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from handqp.errors import InvalidInput
from handqp.rrc.world import CUBE_MASS

__all__ = [
    "FRICTION_SPREAD",
    "MASS_SPREAD",
    "Perturbation",
]

MASS_SPREAD = (0.85, 1.15)
"""Default cube mass range as factors on the nominal mass (our choice)."""

FRICTION_SPREAD = (0.7, 1.0)
"""Default cube friction range as factors on the nominal friction (our choice)."""


def _check_range(value: tuple[float, float] | None, name: str, positive: bool) -> None:
    if value is None:
        return
    try:
        low, high = (float(v) for v in value)
    except (TypeError, ValueError) as err:
        raise InvalidInput(f"{name} must be None or a (low, high) pair, got {value!r}") from err
    if not (math.isfinite(low) and math.isfinite(high)) or low > high:
        raise InvalidInput(f"{name} must be finite with low <= high, got {value!r}")
    if positive and low <= 0:
        raise InvalidInput(f"{name} must be positive, got {value!r}")
    if low < 0:
        raise InvalidInput(f"{name} must be >= 0, got {value!r}")


@dataclass(frozen=True)
class Perturbation:
    """Sim-to-real perturbations (see the module docstring for the defaults' sources).

    Attributes:
        cube_rate_hz: rate of cube pose updates [Hz]; the pose is held in between.
        cube_delay_s: age of the cube pose when it arrives [s] (rounded to control steps).
        cube_position_std_m: std of the Gaussian noise on each position axis [m].
        cube_orientation_std_rad: std of the Gaussian rotation vector (each axis)
            composed with the true orientation [rad].
        cube_mass_range_kg: (low, high) of the per-episode cube mass [kg]; None keeps
            the scene's mass.
        cube_friction_range: (low, high) of the per-episode friction coefficient of the
            cube's surface; None keeps the scene's. Every contact with the cube has its
            product with the partner's coefficient (``SceneConfig.pair_friction``).
        torque_noise_std_Nm: std of the Gaussian noise added to each joint torque [N m].
        actuator_delay_steps: control steps between command and application (0: none).
    """

    cube_rate_hz: float = 10.0
    cube_delay_s: float = 0.025
    cube_position_std_m: float = 0.001
    cube_orientation_std_rad: float = 0.02
    cube_mass_range_kg: tuple[float, float] | None = (
        CUBE_MASS * MASS_SPREAD[0],
        CUBE_MASS * MASS_SPREAD[1],
    )
    cube_friction_range: tuple[float, float] | None = (0.7, 1.0)  # FRICTION_SPREAD * 1.0
    torque_noise_std_Nm: float = 0.005
    actuator_delay_steps: int = 1

    def __post_init__(self) -> None:
        if not (math.isfinite(self.cube_rate_hz) and self.cube_rate_hz > 0):
            raise InvalidInput(f"cube_rate_hz must be finite and > 0, got {self.cube_rate_hz}")
        for name in (
            "cube_delay_s",
            "cube_position_std_m",
            "cube_orientation_std_rad",
            "torque_noise_std_Nm",
        ):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise InvalidInput(f"{name} must be a finite number >= 0, got {value!r}")
        _check_range(self.cube_mass_range_kg, "cube_mass_range_kg", positive=True)
        _check_range(self.cube_friction_range, "cube_friction_range", positive=True)
        delay = self.actuator_delay_steps
        if isinstance(delay, bool) or not isinstance(delay, (int, np.integer)) or delay < 0:
            raise InvalidInput(f"actuator_delay_steps must be an int >= 0, got {delay!r}")

    @classmethod
    def around_cube(cls, mass_kg: float, friction: float, **fields: object) -> Perturbation:
        """Defaults, with mass and friction ranges at the same relative spread around
        ``mass_kg`` [kg] and ``friction`` as the defaults' around 94 g and 1.0."""
        lo_m, hi_m = MASS_SPREAD
        lo_f, hi_f = FRICTION_SPREAD
        ranges: dict[str, object] = {
            "cube_mass_range_kg": (lo_m * mass_kg, hi_m * mass_kg),
            "cube_friction_range": (lo_f * friction, hi_f * friction),
        }
        return cls(**{**ranges, **fields})  # type: ignore[arg-type]

    def update_interval_steps(self, control_dt: float) -> int:
        """Control steps between two cube pose updates (at least 1)."""
        return max(1, int(round(1.0 / (self.cube_rate_hz * control_dt))))

    def cube_delay_steps(self, control_dt: float) -> int:
        """The cube pose delay in whole control steps."""
        return int(round(self.cube_delay_s / control_dt))
