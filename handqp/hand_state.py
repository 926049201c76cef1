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


def frame_tip_bias(hand: HandModel, data: pin.Data) -> np.ndarray:
    r"""Each tip's classical acceleration (of the tip frame's origin, world frame,
    LOCAL_WORLD_ALIGNED) from ``data``'s last forward pass, shape (m, 3) [m/s^2]: after
    a pass at (q, dq) and zero joint acceleration (``computeAllTerms`` or
    ``forwardKinematics(model, data, q, dq, 0)``) it is :math:`\dot J_i \dot q`.
    Pinocchio's ``getFrameClassicalAcceleration`` values, bit for bit, by
    :func:`_tip_bias` on the parent joints' arrays (:meth:`HandModel.tip_bias_views`)."""
    out = np.empty((len(hand.tip_frame_ids), 3))
    _tip_bias(*hand.tip_bias_views(data), hand.tip_placements, out)
    return out


@kernel(inline="always")
def _rotated(R: np.ndarray, row: int, x0: float, x1: float, x2: float) -> float:
    """Entry ``row`` of R x, summed as Eigen's SSE2 product of a (3, 3) matrix and a
    3-vector sums it: rows 0 and 1 left to right (a packet), row 2 as
    r0 x0 + (r1 x1 + r2 x2)."""
    if row < 2:
        return R[row, 0] * x0 + R[row, 1] * x1 + R[row, 2] * x2
    return R[row, 0] * x0 + (R[row, 1] * x1 + R[row, 2] * x2)


@kernel
def _tip_bias(
    rotations: tuple,
    velocities: tuple,
    accelerations: tuple,
    placements: np.ndarray,
    out: np.ndarray,
) -> None:
    r"""out[i] = tip i's classical acceleration (LOCAL_WORLD_ALIGNED) [m/s^2] as
    Pinocchio's ``getFrameClassicalAcceleration`` computes it, from its parent joint's
    rotation R (``rotations[i]``, joint to world), spatial velocity [v; w] and
    acceleration [a; alpha] in the joint frame (``velocities[i]``,
    ``accelerations[i]``, (6,)), and the frame's translation t in the joint
    (``placements[i]``):

    .. math::

        v_f = R (v + w \times t), \quad w_f = R w, \quad
        out_i = R (a + \alpha \times t) + w_f \times v_f,

    each operation in Pinocchio's (Eigen's) order (:func:`_rotated`), so the values
    equal its own bit for bit."""
    for i in range(len(rotations)):
        R, v, a = rotations[i], velocities[i], accelerations[i]
        t0, t1, t2 = placements[i, 0], placements[i, 1], placements[i, 2]
        u0 = v[0] + (v[4] * t2 - v[5] * t1)
        u1 = v[1] + (v[5] * t0 - v[3] * t2)
        u2 = v[2] + (v[3] * t1 - v[4] * t0)
        b0 = a[0] + (a[4] * t2 - a[5] * t1)
        b1 = a[1] + (a[5] * t0 - a[3] * t2)
        b2 = a[2] + (a[3] * t1 - a[4] * t0)
        p0, p1, p2 = (
            _rotated(R, 0, u0, u1, u2),
            _rotated(R, 1, u0, u1, u2),
            _rotated(R, 2, u0, u1, u2),
        )
        w0 = _rotated(R, 0, v[3], v[4], v[5])
        w1 = _rotated(R, 1, v[3], v[4], v[5])
        w2 = _rotated(R, 2, v[3], v[4], v[5])
        out[i, 0] = _rotated(R, 0, b0, b1, b2) + (w1 * p2 - w2 * p1)
        out[i, 1] = _rotated(R, 1, b0, b1, b2) + (w2 * p0 - w0 * p2)
        out[i, 2] = _rotated(R, 2, b0, b1, b2) + (w0 * p1 - w1 * p0)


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

    @property
    def tip_velocities(self) -> np.ndarray:
        """The tips' velocities J_i dq, shape (m, 3) [m/s] (one product of the stacked
        :attr:`jacobian`; a new array)."""
        return (self.jacobian @ self.dq).reshape(-1, 3)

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
        (its joint accelerations are zero), as :func:`frame_tip_bias` reads them.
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
            *views[1:6],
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
