"""Into's contact evidence: tip forces when a sensor gives them, tip gaps otherwise.

Tip forces come in three kinds: force vectors (m, 3) [N], one normal force per
finger (m,) [N] (what the TriFingerPro's scalar sensor gives,
:func:`handqp.tip_sensor.normal_force`), or None (no sensor). Into closes the grasp
on force while forces are known and some tip force has been nonzero during the
phase; with no sensor, or forces that stay exactly zero, it closes on position
instead: every tip centre within ``into_contact_tolerance`` of touching its planned
face (the gap (contact - tip) . n - r, n the inward normal, r the tip radius) on more
than ``into_confirm_steps`` steps (see
:class:`~handqp.control.phases.StateMachineConfig`). The first such close emits a
:class:`~handqp.errors.HandQPWarning`.
"""

from __future__ import annotations

import numpy as np

from handqp.errors import InvalidInput

__all__ = ["checked_tip_forces", "face_gaps", "tip_force_magnitudes"]


def checked_tip_forces(value: np.ndarray, m: int) -> np.ndarray:
    """``value`` as a float array of m force vectors (m, 3) or m normal forces (m,) [N].

    Raises:
        InvalidInput: when it has another shape or holds NaN/inf.
    """
    array = np.asarray(value, dtype=float)
    if array.shape not in ((m, 3), (m,)) or not np.all(np.isfinite(array)):
        raise InvalidInput(
            f"tip_forces must be finite with shape ({m}, 3) (vectors) or ({m},) (normal "
            f"forces) [N], or None, got shape {array.shape}"
        )
    return array


def tip_force_magnitudes(forces: np.ndarray) -> np.ndarray:
    """The contact force on each tip [N], shape (m,): the norm of each (m, 3) vector,
    or the (m,) normal forces unchanged."""
    return np.linalg.norm(forces, axis=1) if forces.ndim == 2 else forces


def face_gaps(
    tips: np.ndarray, contact_points: np.ndarray, contact_normals: np.ndarray, tip_radius: float
) -> np.ndarray:
    """Gap of each tip sphere to its planned face [m], shape (m,): (c - p) . n - r for
    tip centres p, contact points c, inward unit normals n (each (m, 3)) and radius r."""
    return np.einsum("ij,ij->i", contact_points - tips, contact_normals) - tip_radius
