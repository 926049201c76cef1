r"""ContactForceEstimator: each fingertip's contact force from proprioception.

The :class:`~handqp.estimation.momentum_observer.MomentumObserver` gives the external
joint torque :math:`\tau_{ext} = \sum_i J_i^T f_i`, with :math:`f_i` the force acting
on fingertip i (world frame). On the joints of finger i alone,
:math:`\tau_{ext,i} = J_i^T f_i`, so

.. math:: f_i = \operatorname{argmin}_f \|J_{i}^T f - \tau_{ext,i}\|^2 \quad (= J_i^{-T}\tau_{ext,i}
    \text{ for a square, regular } J_i,\text{ as on the TriFinger}),

solved by least squares in general. A force on a link other than the tip is read as a
tip force (the map cannot tell them apart).

Where the hand has the TriFingerPro's scalar push sensor (:mod:`handqp.tip_sensor`)
and the grasp's contact normals are known, an unsaturated reading replaces the
estimate's normal component: with :math:`n_i` the inward face normal (tip into cube),
the force on the tip is :math:`f_i = -F_{n,i}\,n_i + f_{t,i}`, and the sensor's
:math:`F_{n,i}` takes the place of :math:`-n_i \cdot f_i`, the tangential part staying
the observer's. A saturated reading (at least 4.75 N) or one at the no-contact value
leaves the estimate as it is.
"""

from __future__ import annotations

import numpy as np

from handqp.estimation.momentum_observer import MomentumObserver
from handqp.hand_model import HandModel
from handqp.hand_state import HandState
from handqp.tip_sensor import NO_CONTACT_READING, SATURATION_FORCE_N

__all__ = ["ContactForceEstimator", "fuse_normal_force", "tip_forces_from_torque"]


def tip_forces_from_torque(hand: HandModel, state: HandState, torque: np.ndarray) -> np.ndarray:
    """The force on each fingertip [N], shape (m, 3), whose joint torques on its finger
    are ``torque`` [N m] (least squares per finger, see the module)."""
    forces = np.zeros((hand.n_fingers, 3))
    jacobians = state.tip_jacobians
    for i, joints in enumerate(hand.finger_joints):
        Jt = jacobians[i][:, joints].T  # (k, 3)
        if Jt.shape == (3, 3):
            try:
                forces[i] = np.linalg.solve(Jt, torque[joints])
                continue
            except np.linalg.LinAlgError:
                pass
        forces[i] = np.linalg.lstsq(Jt, torque[joints], rcond=1e-6)[0]
    return forces


def fuse_normal_force(forces: np.ndarray, normals: np.ndarray, reading: np.ndarray) -> np.ndarray:
    """``forces`` (m, 3) [N] with the normal component along the inward ``normals``
    (m, 3, unit) set from each unsaturated sensor ``reading`` (m,) (see the module)."""
    fused = np.array(forces, dtype=float)
    for i in range(fused.shape[0]):
        s = float(reading[i])
        if not (NO_CONTACT_READING < s < 1.0) or not np.isfinite(normals[i]).all():
            continue
        measured = SATURATION_FORCE_N * (s - NO_CONTACT_READING)
        estimated = -float(normals[i] @ fused[i])
        fused[i] -= (measured - estimated) * normals[i]
    return fused


class ContactForceEstimator:
    """Tip contact forces from q, dq, the applied torque and the scalar sensor.

    Args:
        hand: the hand.
        gain: the momentum observer's bandwidth K [1/s].
        joint_damping: the platform's viscous joint damping [N m s/rad].
        dt: the control period [s].

    Attributes:
        observer: the :class:`MomentumObserver`.
        forces: the last estimate, shape (m, 3) [N], or None while the observer has no
            estimate.
    """

    def __init__(
        self,
        hand: HandModel,
        gain: float = 200.0,
        joint_damping: float | np.ndarray = 0.0,
        dt: float = 0.001,
    ) -> None:
        self.hand = hand
        self.observer = MomentumObserver(hand, gain, joint_damping, dt)
        self.forces: np.ndarray | None = None

    def reset(self) -> None:
        """A new episode."""
        self.observer.reset()
        self.forces = None

    def update(
        self,
        state: HandState,
        applied: np.ndarray | None,
        reading: np.ndarray | None = None,
        normals: np.ndarray | None = None,
    ) -> np.ndarray | None:
        """One control step (the observer's :meth:`~MomentumObserver.update`), the
        sensor ``reading`` (m,) fused where the inward contact ``normals`` (m, 3) are
        given. Returns :attr:`forces` (None without an estimate)."""
        torque = self.observer.update(state, applied)
        if not self.observer.valid:
            self.forces = None
            return None
        forces = tip_forces_from_torque(self.hand, state, torque)
        if reading is not None and normals is not None:
            reading = np.asarray(reading, dtype=float)
            if reading.shape == (self.hand.n_fingers,) and np.isfinite(reading).all():
                forces = fuse_normal_force(forces, normals, reading)
        self.forces = forces
        return forces
