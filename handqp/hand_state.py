"""HandState: kinematics and dynamics of a hand at one (q, dq), computed once per step."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

if TYPE_CHECKING:
    from handqp.hand_model import HandModel

__all__ = ["HandState"]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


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

    @property
    def jacobian(self) -> np.ndarray:
        """Stacked tip Jacobian [J_1; ...; J_m], shape (3 m, nv)."""
        return self.tip_jacobians.reshape(-1, self.tip_jacobians.shape[-1])

    @classmethod
    def compute(cls, hand: HandModel, q: np.ndarray, dq: np.ndarray) -> HandState:
        """Run Pinocchio once at (q, dq); inputs must already be validated."""
        model, data = hand.model, hand.data
        # One pass gives M (upper triangle), h = nle, g and the joint Jacobians.
        pin.computeAllTerms(model, data, q, dq)
        pin.updateFramePlacements(model, data)
        m = hand.n_fingers
        tips = np.empty((m, 3))
        jac = np.empty((m, 3, model.nv))
        for i, fid in enumerate(hand.tip_frame_ids):
            tips[i] = data.oMf[fid].translation
            jac[i] = pin.getFrameJacobian(model, data, fid, _LWA)[:3]
        M = data.M.copy()
        lower = hand.lower_triangle
        M[lower] = M.T[lower]
        return cls(
            q=q.copy(),
            dq=dq.copy(),
            tip_positions=tips,
            tip_jacobians=jac,
            h=data.nle.copy(),
            g=data.g.copy(),
            M=M,
        )
