"""HandState: kinematics and dynamics of a hand at one (q, dq), computed once per step."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from handqp.compiled import kernel

if TYPE_CHECKING:
    from handqp.hand_model import HandModel

__all__ = ["HandState"]

_compute_all_terms = pin.computeAllTerms
_frame_placements = pin.updateFramePlacements
_classical_acceleration = pin.getFrameClassicalAcceleration
_LOCAL_WORLD_ALIGNED = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def frame_tip_bias(hand: HandModel, data: pin.Data) -> np.ndarray:
    r"""Each tip's classical acceleration (of the tip frame's origin, world frame,
    LOCAL_WORLD_ALIGNED) from ``data``'s last forward pass, shape (m, 3) [m/s^2]: after
    a pass at (q, dq) and zero joint acceleration (``computeAllTerms`` or
    ``forwardKinematics(model, data, q, dq, 0)``) it is :math:`\dot J_i \dot q`."""
    model = hand.model
    return np.array(
        [
            _classical_acceleration(model, data, fid, _LOCAL_WORLD_ALIGNED).linear
            for fid in hand.tip_frame_ids
        ]
    )


@kernel
def _fill(
    q: np.ndarray,
    dq: np.ndarray,
    nle: np.ndarray,
    g: np.ndarray,
    M: np.ndarray,
    J: np.ndarray,
    tips: tuple,
    support: np.ndarray,
    out_q: np.ndarray,
    out_dq: np.ndarray,
    out_h: np.ndarray,
    out_g: np.ndarray,
    out_tips: np.ndarray,
    out_jacobian: np.ndarray,
    out_M: np.ndarray,
) -> None:
    """Copy q, dq, h, g, the tip positions (m, 3), the stacked tip Jacobian (3 m, nv)
    and M (nv, nv) from Pinocchio's data into the ``out_*`` arrays.

    The Jacobian of tip i at its position p_i is Pinocchio's ``getFrameJacobian`` in
    LOCAL_WORLD_ALIGNED: on the columns of the joints that move the tip
    (``support[i]``) the joint Jacobian J = [v; w] (WORLD) shifted to p_i, v - p_i x w,
    zero elsewhere. M is mirrored from its upper triangle (the one Pinocchio's CRBA
    writes).
    """
    nv = q.shape[0]
    for j in range(nv):
        out_q[j] = q[j]
        out_dq[j] = dq[j]
        out_h[j] = nle[j]
        out_g[j] = g[j]
    for i in range(len(tips)):
        p = tips[i]
        px, py, pz = p[0], p[1], p[2]
        out_tips[i, 0], out_tips[i, 1], out_tips[i, 2] = px, py, pz
        row = 3 * i
        for j in range(nv):
            if support[i, j]:
                wx, wy, wz = J[3, j], J[4, j], J[5, j]
                out_jacobian[row, j] = J[0, j] - (py * wz - pz * wy)
                out_jacobian[row + 1, j] = J[1, j] - (pz * wx - px * wz)
                out_jacobian[row + 2, j] = J[2, j] - (px * wy - py * wx)
            else:
                out_jacobian[row, j] = 0.0
                out_jacobian[row + 1, j] = 0.0
                out_jacobian[row + 2, j] = 0.0
    for a in range(nv):
        for b in range(nv):
            out_M[a, b] = M[a, b] if a <= b else M[b, a]


@dataclass(frozen=True)
class HandState:
    r"""Everything the controllers read at one state.

    Attributes:
        q: joint positions, shape (nv,) [rad].
        dq: joint velocities, shape (nv,) [rad/s].
        tip_positions: fingertip positions in the world, shape (m, 3) [m].
        jacobian: stacked linear fingertip Jacobians [J_1; ...; J_m]
            (LOCAL_WORLD_ALIGNED), shape (3 m, nv) [m/rad].
        h: nonlinear effects g(q) + C(q, dq) dq, shape (nv,) [N m].
        g: gravity torques, shape (nv,) [N m].
        M: joint-space mass matrix, shape (nv, nv) [kg m^2].
        tip_bias: each tip's acceleration at zero joint acceleration,
            :math:`\dot J_i \dot q`, shape (m, 3) [m/s^2] (:func:`frame_tip_bias`), when
            the state was computed with ``tip_bias=True``, else None.
    """

    q: np.ndarray
    dq: np.ndarray
    tip_positions: np.ndarray
    jacobian: np.ndarray
    h: np.ndarray
    g: np.ndarray
    M: np.ndarray
    tip_bias: np.ndarray | None = None

    @property
    def tip_jacobians(self) -> np.ndarray:
        """The tip Jacobians J_i, shape (m, 3, nv) [m/rad] (a view of :attr:`jacobian`)."""
        return self.jacobian.reshape(-1, 3, self.jacobian.shape[-1])

    @classmethod
    def compute(
        cls, hand: HandModel, q: np.ndarray, dq: np.ndarray, tip_bias: bool = False
    ) -> HandState:
        """Run Pinocchio once at (q, dq); inputs must already be validated.

        One ``computeAllTerms`` pass gives M (upper triangle), h = nle, g and the joint
        Jacobians, ``updateFramePlacements`` the frame placements (one call for all
        frames costs less than one ``updateFramePlacement`` per tip); one compiled call
        (:func:`_fill`) copies what the controllers read into new arrays. With
        ``tip_bias`` the tips' dJ dq (:attr:`tip_bias`) are read from the same pass
        (its joint accelerations are zero), :func:`frame_tip_bias`.
        """
        model, data = hand.model, hand.data
        _compute_all_terms(model, data, q, dq)
        _frame_placements(model, data)
        views = hand.pinocchio_views()
        nv = q.shape[0]
        support = hand.tip_support
        m = support.shape[0]
        state = cls(
            np.empty(nv),
            np.empty(nv),
            np.empty((m, 3)),
            np.empty((3 * m, nv)),
            np.empty(nv),
            np.empty(nv),
            np.empty((nv, nv)),
            frame_tip_bias(hand, data) if tip_bias else None,
        )
        _fill(
            q,
            dq,
            *views[1:],
            support,
            state.q,
            state.dq,
            state.h,
            state.g,
            state.tip_positions,
            state.jacobian,
            state.M,
        )
        return state
