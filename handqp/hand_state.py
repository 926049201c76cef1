"""HandState: kinematics and dynamics of a hand at one (q, dq), computed once per step."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin
from numba import njit

if TYPE_CHECKING:
    from handqp.hand_model import HandModel

__all__ = ["HandState"]

_compute_all_terms = pin.computeAllTerms
_frame_placements = pin.updateFramePlacements


@njit(cache=True)
def _fill(
    q: np.ndarray,
    dq: np.ndarray,
    nle: np.ndarray,
    g: np.ndarray,
    M: np.ndarray,
    J: np.ndarray,
    tips: tuple,
    support: np.ndarray,
    out: np.ndarray,
) -> None:
    """Write q, dq, h, g, the tip positions, the stacked tip Jacobian and M into ``out``.

    ``out`` is flat, in that order: q, dq, nle, g (nv each), the m tip positions (3 m),
    the stacked linear tip Jacobians (3 m x nv, row major) and M (nv x nv, row major).

    The Jacobian of tip i at its position p_i is Pinocchio's ``getFrameJacobian`` in
    LOCAL_WORLD_ALIGNED, with the same arithmetic: on the columns of the joints that
    move the tip (``support[i]``) the joint Jacobian J = [v; w] (WORLD) shifted to p_i,
    v - p_i x w (Eigen's cross product, term for term), zero elsewhere. M is mirrored
    from its upper triangle (the one Pinocchio's CRBA writes).
    """
    nv = q.shape[0]
    m = len(tips)
    for j in range(nv):
        out[j] = q[j]
        out[nv + j] = dq[j]
        out[2 * nv + j] = nle[j]
        out[3 * nv + j] = g[j]
    base = 4 * nv
    for i in range(m):
        p = tips[i]
        for a in range(3):
            out[base + 3 * i + a] = p[a]
    base += 3 * m
    for i in range(m):
        p = tips[i]
        px = p[0]
        py = p[1]
        pz = p[2]
        row = base + 3 * i * nv
        for j in range(nv):
            if support[i, j]:
                wx = J[3, j]
                wy = J[4, j]
                wz = J[5, j]
                out[row + j] = J[0, j] - (py * wz - pz * wy)
                out[row + nv + j] = J[1, j] - (pz * wx - px * wz)
                out[row + 2 * nv + j] = J[2, j] - (px * wy - py * wx)
            else:
                out[row + j] = 0.0
                out[row + nv + j] = 0.0
                out[row + 2 * nv + j] = 0.0
    base += 3 * m * nv
    for a in range(nv):
        for b in range(nv):
            out[base + a * nv + b] = M[a, b] if a <= b else M[b, a]


@dataclass(frozen=True)
class HandState:
    """Everything the controllers read at one state.

    Attributes:
        q: joint positions, shape (nv,) [rad].
        dq: joint velocities, shape (nv,) [rad/s].
        tip_positions: fingertip positions in the world, shape (m, 3) [m].
        tip_jacobians: linear fingertip Jacobians (LOCAL_WORLD_ALIGNED), shape (m, 3, nv).
        h: nonlinear effects g(q) + C(q, dq) dq, shape (nv,) [N m].
        g: gravity torques, shape (nv,) [N m].
        M: joint-space mass matrix, shape (nv, nv) [kg m^2].
    """

    q: np.ndarray
    dq: np.ndarray
    tip_positions: np.ndarray
    tip_jacobians: np.ndarray
    h: np.ndarray
    g: np.ndarray
    M: np.ndarray

    @cached_property
    def jacobian(self) -> np.ndarray:
        """Stacked tip Jacobian [J_1; ...; J_m], shape (3 m, nv) (a view of tip_jacobians)."""
        return self.tip_jacobians.reshape(-1, self.tip_jacobians.shape[-1])

    @classmethod
    def compute(cls, hand: HandModel, q: np.ndarray, dq: np.ndarray) -> HandState:
        """Run Pinocchio once at (q, dq); inputs must already be validated.

        One ``computeAllTerms`` pass gives M (upper triangle), h = nle, g and the joint
        Jacobians, ``updateFramePlacements`` the frame placements (one call for all
        frames costs less than one ``updateFramePlacement`` per tip). One compiled call
        (:func:`_fill`) then copies what is needed from Pinocchio's data, through
        arrays that view it (:meth:`HandModel._views_of`), into a single new array, of
        which the fields are views: the tip Jacobians from the joint Jacobians as
        ``getFrameJacobian`` computes them (the same bits), M mirrored. Per step this
        costs a third of the ``getFrameJacobian`` calls, the stacking and the copies it
        replaces.
        """
        model, data = hand.model, hand.data
        _compute_all_terms(model, data, q, dq)
        _frame_placements(model, data)
        views = hand._pinocchio_views
        if views[0] is not data:
            views = hand._views_of(data)
        out = np.empty(hand._state_size)
        _fill(q, dq, *views[1:], hand._tip_support, out)
        nv, m = hand._nv, hand._tip_support.shape[0]
        s_dq, s_h, s_g, s_tips, s_jac, s_m = hand._state_offsets
        jacobian = out[s_jac:s_m].reshape(3 * m, nv)
        # Fill the frozen fields directly: the generated __init__ sets each field through
        # object.__setattr__, which costs more than the rest of this bookkeeping.
        state = object.__new__(cls)
        state.__dict__.update(
            q=out[:s_dq],
            dq=out[s_dq:s_h],
            tip_positions=out[s_tips:s_jac].reshape(m, 3),
            tip_jacobians=jacobian.reshape(m, 3, nv),
            h=out[s_h:s_g],
            g=out[s_g:s_tips],
            M=out[s_m:].reshape(nv, nv),
            jacobian=jacobian,
        )
        return state
