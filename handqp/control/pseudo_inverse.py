"""PseudoInverseInnerMap: the seed's damped pseudo-inverse inner map.

.. math::

    u = J^T (J J^T + \\lambda I)^{-1} F, \\qquad
    \\tau = \\mathrm{clip}(h + u, -\\tau_{max}, \\tau_{max})

with J the stacked fingertip Jacobians, F the stacked Cartesian commands and h the
nonlinear effects (gravity and Coriolis).

The controller evaluates this in one compiled kernel (:mod:`handqp.compiled`;
:func:`damped_command`: J J^T, its Cholesky factorisation, the two triangular
solves, J^T, the sum and the clip), since at 9 x 9 each numpy or LAPACK call costs more
than its arithmetic. It agrees with the numpy/LAPACK formula
(:func:`damped_pseudo_inverse_torque`, LU) to rounding (relative 1e-15 over
closed-loop states), not bit for bit. Where the compiled factorisation fails (J J^T not
numerically positive definite, e.g. singular with zero damping, or non-finite) the
controller evaluates the numpy formula instead, with its results and its LinAlgError.
"""

from __future__ import annotations

import numpy as np

from handqp.checks import all_finite
from handqp.compiled import kernel
from handqp.control.command import CartesianCommand
from handqp.control.inner_map import Status, TorqueResult
from handqp.errors import InvalidInput
from handqp.hand_model import HandModel
from handqp.hand_state import HandState
from handqp.linalg import cholesky, cholesky_solve
from handqp.solvers.status import SolveStatus

__all__ = [
    "PseudoInverseController",
    "PseudoInverseInnerMap",
    "damped_command",
    "damped_pseudo_inverse_torque",
]


def damped_pseudo_inverse_torque(
    jacobian: np.ndarray, forces: np.ndarray, damping: float
) -> np.ndarray:
    """Return u = J^T (J J^T + damping I)^-1 F for a stacked (3m, nv) Jacobian."""
    jjt = jacobian @ jacobian.T
    jjt.reshape(-1)[:: jjt.shape[0] + 1] += damping  # the diagonal, as a view
    rhs = forces.reshape(-1)
    return jacobian.T @ np.linalg.solve(jjt, rhs)


@kernel
def damped_command(
    jacobian: np.ndarray,
    forces: np.ndarray,
    bias: np.ndarray,
    damping: float,
    tau_max: np.ndarray,
    tau: np.ndarray,
    work: np.ndarray,
) -> int:
    """Write tau = clip(bias + J^T (J J^T + damping I)^-1 F, -tau_max, tau_max); a status.

    Args:
        jacobian: stacked tip Jacobians J, shape (3 m, nv).
        forces: Cartesian commands F, shape (m, 3), finite.
        bias: nonlinear effects h, shape (nv,) [N m].
        damping: lambda >= 0.
        tau_max: torque limits, shape (nv,) [N m].
        tau: output, shape (nv,) [N m].
        work: workspace, at least 2 n^2 + n floats for n = 3 m.

    Returns:
        A :class:`~handqp.solvers.status.SolveStatus`: OK or CLIPPED (whether the clip
        changed an entry; a NaN entry of bias + u stays NaN and counts as clipped, as
        with np.clip), or NOT_POSITIVE_DEFINITE when the Cholesky factorisation of
        J J^T + damping I fails (a pivot <= 0 or NaN) or its solution is not finite (tau
        is then not written and the caller evaluates the numpy formula), or
        INVALID_WORKSPACE (``work`` shorter than 2 n^2 + n; nothing written).
    """
    n, nv = jacobian.shape
    if work.shape[0] < 2 * n * n + n:
        return SolveStatus.INVALID_WORKSPACE.value
    gram = work[: n * n].reshape((n, n))
    for a in range(n):
        for b in range(a + 1):
            s = 0.0
            for j in range(nv):
                s += jacobian[a, j] * jacobian[b, j]
            gram[a, b] = s
        gram[a, a] += damping
    factor = work[n * n : 2 * n * n].reshape((n, n))
    if not cholesky(gram, factor):
        return SolveStatus.NOT_POSITIVE_DEFINITE.value
    x = work[2 * n * n : 2 * n * n + n].reshape((n, 1))
    for a in range(n):
        x[a, 0] = forces[a // 3, a % 3]
    cholesky_solve(factor, x)
    for a in range(n):
        if not np.isfinite(x[a, 0]):
            return SolveStatus.NOT_POSITIVE_DEFINITE.value
    status = SolveStatus.OK.value
    for j in range(nv):
        u = 0.0
        for a in range(n):
            u += jacobian[a, j] * x[a, 0]
        raw = bias[j] + u
        limit = tau_max[j]
        # np.minimum(np.maximum(raw, -limit), limit), NaN propagating
        clipped = raw
        if raw > limit:
            clipped = limit
        elif raw < -limit:
            clipped = -limit
        if clipped != raw:
            status = SolveStatus.CLIPPED.value
        tau[j] = clipped
    return status


class PseudoInverseInnerMap:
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
        self._shape = (hand.n_fingers, 3)
        self._tau_max = hand.tau_max
        n = 3 * hand.n_fingers
        self._work = np.empty(2 * n * n + n)  # damped_command's workspace
        # load (or compile, the first time after installation) the compiled map now,
        # not inside the first control step
        damped_command(
            np.eye(3 * hand.n_fingers, hand.nv),
            np.zeros(self._shape),
            np.zeros(hand.nv),
            1.0,
            self._tau_max,
            np.empty(hand.nv),
            self._work,
        )

    def torque(self, state: HandState, command: CartesianCommand) -> TorqueResult:
        """Map the command to a clipped torque; records whether clipping changed it."""
        forces = command.forces
        if type(forces) is not np.ndarray or forces.dtype != np.float64:
            forces = np.asarray(forces, dtype=float)
        if forces.shape != self._shape or not all_finite(forces):
            tau = self.hand.clip_torque(state.h)
            return TorqueResult(
                tau, Status.FALLBACK, fallback=True, detail="invalid command: holding gravity"
            )
        h = state.h
        jacobian = state.jacobian
        tau = np.empty(h.shape[0])
        status = _NOT_POSITIVE_DEFINITE
        if (
            jacobian.dtype == np.float64
            and jacobian.shape == (forces.size, h.shape[0])
            and h.dtype == np.float64
        ):
            status = damped_command(
                jacobian, forces, h, self.damping, self._tau_max, tau, self._work
            )
        if status != _OK and status != _CLIPPED:
            # the numpy formula: its result, or its LinAlgError for a singular system
            raw = h + damped_pseudo_inverse_torque(jacobian, forces, self.damping)
            tau = self.hand.clip_torque(raw)
            # lists of floats compare as the arrays do elementwise (NaN differs from
            # itself), without numpy's comparison and reduction calls
            clipped = tau.tolist() != raw.tolist()
        else:
            clipped = status == _CLIPPED
        return TorqueResult(tau, Status.CLIPPED if clipped else Status.OK, clipped)


PseudoInverseController = PseudoInverseInnerMap
"""Alias of :class:`PseudoInverseInnerMap`."""


# read once, not per step
_OK, _CLIPPED = SolveStatus.OK.value, SolveStatus.CLIPPED.value
_NOT_POSITIVE_DEFINITE = SolveStatus.NOT_POSITIVE_DEFINITE.value
