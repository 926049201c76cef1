"""Observation: what a controller sees at one control step.

It is plain numpy, independent of the simulator: :mod:`handqp.sim` fills it from
MuJoCo, a robot driver can fill it from the real hand.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from handqp.errors import InvalidInput

__all__ = ["Observation", "check_step"]


def check_step(step: object) -> int:
    """``step`` as the control step index it must be: an integer >= 0.

    An integral float (``5.0``) counts as an integer.

    Raises:
        InvalidInput: ``step`` is not a non-negative integer (NaN, inf, 2.5, -1, None).
    """
    if type(step) is int and step >= 0:
        return step
    if isinstance(step, int | np.integer) and not isinstance(step, bool) and step >= 0:
        return int(step)
    if (
        isinstance(step, float | np.floating)
        and math.isfinite(step)
        and step >= 0
        and float(step).is_integer()
    ):
        return int(step)
    raise InvalidInput(f"observation.step must be an integer >= 0, got {step!r}")


@dataclass(frozen=True)
class Observation:
    """One observation of the hand and the cube.

    Attributes:
        t: time since the start of the episode [s].
        step: control step index since the start of the episode.
        q: joint positions, shape (nv,) [rad].
        dq: joint velocities, shape (nv,) [rad/s].
        tau: torque applied at the previous step (after clipping), shape (nv,) [N m].
        cube_position: cube centre in the world frame, shape (3,) [m].
        cube_orientation: cube orientation quaternion (x, y, z, w), shape (4,).
        tip_forces: contact force exerted on each fingertip, world frame, shape (m, 3)
            [N], or None where the source has no force vector (the TriFingerPro's
            sensor gives a scalar, :attr:`tip_force_sensor`).
        contact_torque: joint torques of every contact force acting on the hand
            (fingertips and links), shape (nv,) [N m], or None where the source cannot
            tell. The simulator gives MuJoCo's exact value; on a robot it is what a
            momentum observer estimates as the external joint torque.
        tip_force_sensor: the scalar push-sensor reading of each finger, shape (m,),
            in [0, 1] (:mod:`handqp.tip_sensor`: s = clip(F_n / 5 N + 0.05, 0, 1)), or
            None without such a sensor. Controllers use it when ``tip_forces`` is None.
        cube_pose_step: the control step at which ``cube_position`` and
            ``cube_orientation`` were captured (the step itself for an exact pose, an
            earlier one under a camera's delay), or None where it is not known.
    """

    t: float
    step: int
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    cube_position: np.ndarray
    cube_orientation: np.ndarray
    tip_forces: np.ndarray | None
    contact_torque: np.ndarray | None = None
    tip_force_sensor: np.ndarray | None = None
    cube_pose_step: int | None = None

    @classmethod
    def _from_fields(cls, **fields: object) -> Observation:
        """Build from every field by name, skipping the generated ``__init__``.

        A frozen dataclass's ``__init__`` sets each field through ``object.__setattr__``;
        the simulator builds one observation per control step, so it fills the instance
        dictionary at once instead (same object, a third of the cost).
        """
        observation = object.__new__(cls)
        observation.__dict__.update(fields)
        return observation
