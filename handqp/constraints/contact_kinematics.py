r"""ContactKinematics: every fingertip moves with the cube point it holds."""

from __future__ import annotations

from typing import TYPE_CHECKING, cast

import numpy as np

from handqp.constraints.equality_constraint import EqualityConstraint, LinearEquality
from handqp.linalg import cross
from handqp.tasks.object_wrench_task import grasp_matrix

if TYPE_CHECKING:
    from handqp.hand_state import HandState
    from handqp.wholehand_variables import WholeHandStep

__all__ = ["ContactKinematics", "grasp_holding_acceleration"]


def grasp_holding_acceleration(state: HandState, step: WholeHandStep) -> np.ndarray:
    r"""The grasp-holding acceleration of each tip, shape (m, 3) [m/s^2]:

    .. math:: k_g (p_i^* - p_i) + d_g (v_i^* - v_i), \qquad
        v_i^* = v_c + \omega \times (p_i^* - c), \quad v_i = J_i \dot q

    (p_i*: the grasp-time tip centre carried with the cube, ``step.tip_targets``).
    """
    tips = state.tip_positions
    velocities = state.tip_jacobians @ state.dq
    targets = step.tip_targets
    target_velocities = step.cube_velocity + cross(
        step.cube_angular_velocity, targets - step.cube_position
    )
    return step.grasp_stiffness * (targets - tips) + step.grasp_damping * (
        target_velocities - velocities
    )


class ContactKinematics(EqualityConstraint):
    r"""Each tip centre p_i accelerates with the cube point it coincides with.

    .. math::

        J_i \ddot q + \dot J_i \dot q = a + \alpha \times r_i
            + \omega \times (\omega \times r_i) + k_g (p_i^* - p_i) + d_g (v_i^* - v_i),
        \qquad r_i = p_i - c

    written as rows over x: :math:`J_i \ddot q - a + [r_i]_\times \alpha = -\dot J_i
    \dot q + \omega \times (\omega \times r_i) + \ldots` [m/s^2], 3 per finger. The
    last two terms (:func:`grasp_holding_acceleration`) hold the grasp geometry
    (Baumgarte style): with k_g = d_g = 0 the rows are the rigid-contact kinematics.
    """

    def compute(self, state: HandState, step: object) -> LinearEquality:
        """The 3 m rows over x (:class:`~handqp.wholehand_variables.WholeHandVariables`)."""
        step = cast("WholeHandStep", step)
        var = step.variables
        m = var.n_fingers
        tips = state.tip_positions
        A = np.zeros((3 * m, var.n))
        A[:, var.ddq] = state.jacobian
        A[:, var.acceleration] = np.tile(-np.eye(3), (m, 1))
        # [r_i]x alpha = -alpha x r_i; the grasp matrix at the tip centres holds the
        # blocks [r_i]x side by side, and [r_i]x^T = -[r_i]x stacks them
        A[:, var.angular_acceleration] = -grasp_matrix(tips, step.cube_position)[3:].T
        omega = step.cube_angular_velocity
        r = tips - step.cube_position
        centripetal = cross(omega, cross(omega, r))
        b = -step.tip_bias + centripetal + grasp_holding_acceleration(state, step)
        return LinearEquality(A, b.ravel())
