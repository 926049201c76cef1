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
_frame_placement = pin.updateFramePlacement
_frame_jacobian = pin.getFrameJacobian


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
        # Only the tip frames are needed, not every frame's placement:
        # updateFramePlacement computes one frame's placement and returns it (cheaper
        # than indexing data.oMf), and getFrameJacobian works from the same product.
        tips = []
        jacobians = []
        for fid in hand.tip_frame_ids:
            tips.append(_frame_placement(model, data, fid).translation)
            jacobians.append(_frame_jacobian(model, data, fid, _LWA)[:3])
        # Fill the frozen fields directly: the generated __init__ sets each field through
        # object.__setattr__, which costs more than the rest of this bookkeeping.
        state = object.__new__(cls)
        state.__dict__.update(
            q=q.copy(),
            dq=dq.copy(),
            tip_positions=np.array(tips),
            tip_jacobians=np.array(jacobians),
            h=data.nle.copy(),
            g=data.g.copy(),
            # one gather copies the upper triangle into both halves
            M=data.M.take(hand._symmetric_index),
        )
        return state
