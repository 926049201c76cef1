"""PseudoInverseController: the seed's damped pseudo-inverse inner map.

.. math::

    u = J^T (J J^T + \\lambda I)^{-1} F, \\qquad
    \\tau = \\mathrm{clip}(h + u, -\\tau_{max}, \\tau_{max})

with J the stacked fingertip Jacobians, F the stacked Cartesian commands and h the
nonlinear effects (gravity and Coriolis).
"""

from __future__ import annotations

import numpy as np

from handqp.checks import all_finite
from handqp.control.command import CartesianCommand
from handqp.control.inner_map import TorqueResult
from handqp.errors import InvalidInput
from handqp.hand_model import HandModel
from handqp.hand_state import HandState

__all__ = ["PseudoInverseController", "damped_pseudo_inverse_torque"]

try:  # the LAPACK gesv gufunc that np.linalg.solve calls for an (n,) right-hand side
    from numpy.linalg._umath_linalg import solve1 as _gesv
except ImportError:  # pragma: no cover - numpy moved its private module
    _gesv = None


def _solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.linalg.solve(a, b)`` bit for bit, for a float64 (n, n) ``a`` and (n,) ``b``.

    The wrapper of np.linalg.solve (shape and type checks, type promotion) costs more
    than the 9 x 9 solve itself, so the gufunc it wraps is called directly: the same
    LAPACK routine on the same arrays, the same solution. The gufunc flags a singular
    matrix as an invalid value and returns NaNs; that case (and any other non-finite
    solution) is answered by np.linalg.solve itself, which raises its LinAlgError.
    """
    if _gesv is not None and a.dtype == np.float64 and b.dtype == np.float64:
        with np.errstate(invalid="ignore"):  # no RuntimeWarning before the LinAlgError
            x = _gesv(a, b, signature="dd->d")
        if all_finite(x):
            return x
    return np.linalg.solve(a, b)


def damped_pseudo_inverse_torque(
    jacobian: np.ndarray, forces: np.ndarray, damping: float
) -> np.ndarray:
    """Return u = J^T (J J^T + damping I)^-1 F for a stacked (3m, nv) Jacobian."""
    jjt = jacobian @ jacobian.T
    jjt.reshape(-1)[:: jjt.shape[0] + 1] += damping  # the diagonal, as a view
    rhs = forces.reshape(-1)
    if jjt.shape == (rhs.size, rhs.size):  # else np.linalg.solve raises its error
        return jacobian.T @ _solve(jjt, rhs)
    return jacobian.T @ np.linalg.solve(jjt, rhs)


class PseudoInverseController:
    """The seed's inner map: damped pseudo-inverse plus nonlinear-effect compensation.

    Args:
        hand: the hand whose torque limits clip the command.
        damping: the damping lambda of the pseudo-inverse (1e-6 in the seed code).
    """

    def __init__(self, hand: HandModel, damping: float = 1e-6) -> None:
        if not np.isfinite(damping) or damping < 0:
            raise InvalidInput(f"damping must be finite and >= 0, got {damping}")
        self.hand = hand
        self.damping = float(damping)

    def torque(self, state: HandState, command: CartesianCommand) -> TorqueResult:
        """Map the command to a clipped torque; records whether clipping changed it."""
        forces = np.asarray(command.forces, dtype=float)
        if forces.shape != (self.hand.n_fingers, 3) or not all_finite(forces):
            tau = self.hand.clip_torque(state.h)
            return TorqueResult(tau=tau, status="invalid command: holding gravity", fallback=True)
        raw = state.h + damped_pseudo_inverse_torque(state.jacobian, forces, self.damping)
        tau = self.hand.clip_torque(raw)
        # lists of floats compare as the arrays do elementwise (NaN differs from
        # itself), without numpy's comparison and reduction calls
        clipped = tau.tolist() != raw.tolist()
        return TorqueResult(tau=tau, status="clipped" if clipped else "ok", clipped=clipped)
