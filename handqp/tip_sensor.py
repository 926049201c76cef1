"""Tip sensor: the TriFingerPro's scalar fingertip force reading and its inverse.

The robot's push sensor gives one value per finger in [0, 1], with no direction. The
official simulator (``trifinger_simulation.SimFinger``, 2.0.0) models it from the sum
F_n of the normal forces of the fingertip's contacts [N]:

.. math::

    s = \\operatorname{clip}(F_n / 5\\,\\mathrm{N} + 0.05,\\ 0,\\ 1)

(saturation force 5 N, no-contact value 0.05). :func:`normal_force` inverts it inside
the unsaturated range: F_n = 5 N (s - 0.05), at least 0; a reading of 1 means "at
least 4.75 N".
"""

from __future__ import annotations

import numpy as np

from handqp.compiled import kernel
from handqp.errors import InvalidInput
from handqp.linalg import clip

__all__ = [
    "NO_CONTACT_READING",
    "SATURATION_FORCE_N",
    "normal_force",
    "reading",
    "sensor_reading",
]

SATURATION_FORCE_N = 5.0
"""Force of a full-scale reading above the no-contact value [N]."""

NO_CONTACT_READING = 0.05
"""Reading without contact."""


@kernel(inline="always")
def reading(normal_force_N: float) -> float:
    """The reading of one finger for its summed normal contact force [N] (see the
    module; NaN stays NaN)."""
    return clip(normal_force_N / SATURATION_FORCE_N + NO_CONTACT_READING, 0.0, 1.0)


@kernel
def _readings(force: np.ndarray, out: np.ndarray) -> None:
    for i in range(force.shape[0]):
        out[i] = reading(force[i])


def sensor_reading(normal_force_N: np.ndarray) -> np.ndarray:
    """The scalar reading of each finger for its summed normal contact force [N], an
    array of the forces' shape (:func:`reading` of each)."""
    force = np.asarray(normal_force_N, dtype=np.float64)
    flat = np.ascontiguousarray(force).reshape(-1)
    out = np.empty(flat.shape[0])
    _readings(flat, out)
    return out.reshape(force.shape)


def normal_force(reading: np.ndarray, n_fingers: int | None = None) -> np.ndarray:
    """The normal force [N] of each finger's reading (0 at or below the no-contact
    value; 4.75 N for a saturated reading, a lower bound).

    Raises:
        InvalidInput: the readings are not finite values in [0, 1] (of shape
            ``(n_fingers,)`` when given).
    """
    s = np.asarray(reading, dtype=float)
    if s.ndim != 1 or (n_fingers is not None and s.shape != (n_fingers,)):
        expected = f"({n_fingers},)" if n_fingers is not None else "(m,)"
        raise InvalidInput(
            f"tip_force_sensor must hold one reading per finger, shape {expected}, "
            f"got shape {s.shape}"
        )
    if not (np.all(np.isfinite(s)) and np.all(s >= 0.0) and np.all(s <= 1.0)):
        raise InvalidInput(
            f"tip_force_sensor readings must be finite and in [0, 1] "
            f"(s = clip(F_n / {SATURATION_FORCE_N} N + {NO_CONTACT_READING}, 0, 1)), got {s!r}"
        )
    return np.maximum(SATURATION_FORCE_N * (s - NO_CONTACT_READING), 0.0)
