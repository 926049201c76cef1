r"""ContactKinematics: every fingertip moves with the cube point it holds."""

from __future__ import annotations

from typing import TYPE_CHECKING, cast

import numpy as np

from handqp.compiled import kernel
from handqp.constraints.equality_constraint import EqualityConstraint, LinearEquality
from handqp.wholehand_variables import ACCELERATION, ANGULAR

if TYPE_CHECKING:
    from handqp.hand_state import HandState
    from handqp.wholehand_variables import WholeHandStep

__all__ = [
    "ContactKinematics",
    "contact_kinematics_rows",
    "grasp_holding",
    "grasp_holding_acceleration",
]


@kernel
def grasp_holding(
    J: np.ndarray,
    dq: np.ndarray,
    tips: np.ndarray,
    targets: np.ndarray,
    center: np.ndarray,
    velocity: np.ndarray,
    omega: np.ndarray,
    stiffness: float,
    damping: float,
    out: np.ndarray,
) -> None:
    """:func:`grasp_holding_acceleration` into out (m, 3), from the stacked tip Jacobian
    J (3 m, nv), dq, the tip centres, their targets p_i* (m, 3), the cube centre, its
    velocity and angular velocity."""
    nv = dq.shape[0]
    for i in range(tips.shape[0]):
        rx = targets[i, 0] - center[0]
        ry = targets[i, 1] - center[1]
        rz = targets[i, 2] - center[2]
        target_velocity = (
            velocity[0] + omega[1] * rz - omega[2] * ry,
            velocity[1] + omega[2] * rx - omega[0] * rz,
            velocity[2] + omega[0] * ry - omega[1] * rx,
        )
        for r in range(3):
            tip_velocity = 0.0
            for j in range(nv):
                tip_velocity += J[3 * i + r, j] * dq[j]
            out[i, r] = stiffness * (targets[i, r] - tips[i, r]) + damping * (
                target_velocity[r] - tip_velocity
            )


@kernel
def contact_kinematics_rows(
    A: np.ndarray,
    b: np.ndarray,
    row: int,
    offsets: np.ndarray,
    J: np.ndarray,
    tips: np.ndarray,
    center: np.ndarray,
    omega: np.ndarray,
    bias: np.ndarray,
    holding: np.ndarray,
) -> None:
    """:class:`ContactKinematics`' 3 m rows into A[row:row + 3 m] (zero elsewhere in
    those rows beforehand) and b; J: the stacked tip Jacobian (3 m, nv) (ddq starts at
    column 0), ``bias``: dJ_i dq and ``holding``: :func:`grasp_holding`, both (m, 3)."""
    nv = J.shape[1]
    acceleration, angular = offsets[ACCELERATION], offsets[ANGULAR]
    for i in range(tips.shape[0]):
        rx = tips[i, 0] - center[0]
        ry = tips[i, 1] - center[1]
        rz = tips[i, 2] - center[2]
        k = row + 3 * i
        for r in range(3):
            for j in range(nv):
                A[k + r, j] = J[3 * i + r, j]
            A[k + r, acceleration + r] = -1.0
        # [r_i]x alpha = -alpha x r_i
        A[k, angular + 1], A[k, angular + 2] = -rz, ry
        A[k + 1, angular], A[k + 1, angular + 2] = rz, -rx
        A[k + 2, angular], A[k + 2, angular + 1] = -ry, rx
        # omega x (omega x r_i)
        wx = omega[1] * rz - omega[2] * ry
        wy = omega[2] * rx - omega[0] * rz
        wz = omega[0] * ry - omega[1] * rx
        b[k] = -bias[i, 0] + omega[1] * wz - omega[2] * wy + holding[i, 0]
        b[k + 1] = -bias[i, 1] + omega[2] * wx - omega[0] * wz + holding[i, 1]
        b[k + 2] = -bias[i, 2] + omega[0] * wy - omega[1] * wx + holding[i, 2]


def grasp_holding_acceleration(state: HandState, step: WholeHandStep) -> np.ndarray:
    r"""The grasp-holding acceleration of each tip, shape (m, 3) [m/s^2]:

    .. math:: k_g (p_i^* - p_i) + d_g (v_i^* - v_i), \qquad
        v_i^* = v_c + \omega \times (p_i^* - c), \quad v_i = J_i \dot q

    (p_i*: the grasp-time tip centre carried with the cube, ``step.tip_targets``).
    """
    out = np.empty((step.tip_targets.shape[0], 3))
    grasp_holding(
        state.jacobian,
        state.dq,
        state.tip_positions,
        _f64(step.tip_targets),
        _f64(step.cube_position),
        _f64(step.cube_velocity),
        _f64(step.cube_angular_velocity),
        float(step.grasp_stiffness),
        float(step.grasp_damping),
        out,
    )
    return out


def _f64(value: object) -> np.ndarray:
    return np.ascontiguousarray(value, dtype=float)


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
        A = np.zeros((3 * m, var.n))
        b = np.empty(3 * m)
        contact_kinematics_rows(
            A,
            b,
            0,
            var.offsets,
            state.jacobian,
            state.tip_positions,
            _f64(step.cube_position),
            _f64(step.cube_angular_velocity),
            _f64(step.tip_bias),
            grasp_holding_acceleration(state, step),
        )
        return LinearEquality(A, b)
