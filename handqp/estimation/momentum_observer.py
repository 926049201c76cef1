r"""MomentumObserver: the external joint torque from q, dq and the applied torque.

The hand's dynamics with the contacts' generalised force :math:`\tau_{ext}`,

.. math:: M(q)\,\ddot q + h(q, \dot q) = \tau_j + \tau_{ext},

integrated over one control period :math:`\Delta t` as the simulators do (semi-implicit
Euler at the step's inertia), give the momentum balance of step k,

.. math:: M_k (\dot q_{k+1} - \dot q_k) = \Delta t\,(\tau_{j,k} + \tau_{ext,k} - h_k),

so the residual :math:`\rho_k = M_k (\dot q_{k+1} - \dot q_k)/\Delta t + h_k - \tau_{j,k}`
is the step's external torque, without a joint acceleration (no numerical
differentiation of dq beyond one step's momentum change). The observer returns it
through a first-order filter of gain K [1/s], :math:`r \leftarrow r + (1 - e^{-K \Delta
t})(\rho - r)`: the discrete form of the generalised-momentum observer
:math:`\dot r = K(\tau_{ext} - r)` (De Luca and Mattone), whose gain trades lag for
noise.

The joint torque :math:`\tau_j` is the applied torque ``observation.tau`` less the
platform's joint damping and clipped again (:mod:`handqp.sim.actuation` models the
same), with the damping at the velocity the step began with.
"""

from __future__ import annotations

import math

import numpy as np

from handqp.compiled import kernel
from handqp.errors import InvalidInput
from handqp.hand_model import HandModel
from handqp.hand_state import HandState
from handqp.linalg import clip

__all__ = ["MomentumObserver", "momentum_residual"]


@kernel
def momentum_residual(
    M: np.ndarray,
    h: np.ndarray,
    dq_before: np.ndarray,
    dq_after: np.ndarray,
    applied: np.ndarray,
    damping: np.ndarray,
    tau_max: np.ndarray,
    dt: float,
    out: np.ndarray,
) -> None:
    """out = M (dq_after - dq_before) / dt + h - clip(applied - damping * dq_before,
    -tau_max, tau_max): the external torque of one step [N m] (see the module)."""
    n = h.shape[0]
    for a in range(n):
        acc = h[a]
        for b in range(n):
            acc += M[a, b] * (dq_after[b] - dq_before[b]) / dt
        out[a] = acc - clip(applied[a] - damping[a] * dq_before[a], -tau_max[a], tau_max[a])


class MomentumObserver:
    """The external joint torque of a hand (see the module).

    Args:
        hand: the hand (its torque limits clip the joint torque as the platform does).
        gain: K, the observer's bandwidth [1/s].
        joint_damping: the platform's viscous joint damping [N m s/rad], a number or
            shape (nv,) (the TriFingerPro's: :data:`handqp.rrc.world.JOINT_DAMPING`).
        dt: the control period [s].

    Attributes:
        torque: the estimate, shape (nv,) [N m] (zeros until two states were seen).
        valid: the estimate has been updated since :meth:`reset`.
    """

    def __init__(
        self,
        hand: HandModel,
        gain: float = 200.0,
        joint_damping: float | np.ndarray = 0.0,
        dt: float = 0.001,
    ) -> None:
        if not (math.isfinite(gain) and gain > 0):
            raise InvalidInput(f"gain must be finite and > 0 [1/s], got {gain!r}")
        if not (math.isfinite(dt) and dt > 0):
            raise InvalidInput(f"dt must be finite and > 0 [s], got {dt!r}")
        damping = np.broadcast_to(np.asarray(joint_damping, dtype=float), (hand.nv,)).copy()
        if not (np.isfinite(damping).all() and np.all(damping >= 0)):
            raise InvalidInput(f"joint_damping must be >= 0 [N m s/rad], got {joint_damping!r}")
        self.hand = hand
        self.gain = float(gain)
        self.dt = float(dt)
        self.joint_damping = damping
        self._alpha = 1.0 - math.exp(-self.gain * self.dt)
        self._raw = np.zeros(hand.nv)
        self.reset()

    def reset(self) -> None:
        """Forget the past (a new episode)."""
        self.torque = np.zeros(self.hand.nv)
        self.valid = False
        self._last: HandState | None = None

    def update(self, state: HandState, applied: np.ndarray | None) -> np.ndarray:
        """One control step: ``state`` now and ``applied``, the torque that acted since
        the last state [N m] (``observation.tau``). Returns :attr:`torque`.

        A state or torque that is not finite, or a torque of another shape than (nv,),
        restarts the observer (the estimate keeps
        its last value and ``valid`` turns False until two good states were seen).
        """
        last = self._last
        finite = np.isfinite(state.dq).all() and np.isfinite(state.h).all()
        if applied is not None:
            applied = np.asarray(applied, dtype=float)
        if (
            applied is None
            or applied.shape != (self.hand.nv,)
            or not finite
            or not np.isfinite(applied).all()
        ):
            self._last = None
            self.valid = False
            return self.torque
        if last is not None:
            momentum_residual(
                last.M,
                last.h,
                last.dq,
                state.dq,
                applied,
                self.joint_damping,
                self.hand.tau_max,
                self.dt,
                self._raw,
            )
            if self.valid:
                self.torque += self._alpha * (self._raw - self.torque)
            else:
                self.torque[:] = self._raw
            self.valid = True
        self._last = state
        return self.torque
