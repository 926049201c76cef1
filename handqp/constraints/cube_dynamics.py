r"""CubeDynamics: the grasped cube's Newton-Euler equations as equality rows."""

from __future__ import annotations

from typing import TYPE_CHECKING, cast

import numpy as np

from handqp.constraints.equality_constraint import EqualityConstraint, LinearEquality
from handqp.linalg import cross
from handqp.tasks.object_wrench_task import GRAVITY

if TYPE_CHECKING:
    from handqp.hand_state import HandState
    from handqp.wholehand_variables import WholeHandStep

__all__ = ["CubeDynamics"]


class CubeDynamics(EqualityConstraint):
    r"""Newton-Euler equations of the cube, world frame, about its centre c.

    .. math::

        m_o a - \sum_i f_i - f_t e_z = m_o g, \qquad
        I_c \alpha - \sum_i (p_i - c) \times f_i = -\omega \times I_c \omega

    f_i is the force tip i exerts on the cube at its contact point p_i (world) [N],
    f_t the table's vertical support force [N] (a variable only while the cube is at
    the floor; it is taken to act below the centre, so it has no moment about c), m_o
    the mass [kg], I_c the inertia about c (world) [kg m^2], g the gravity
    [m/s^2]. Rows: 3 [N], then 3 [N m].

    Args:
        gravity: g, shape (3,) [m/s^2].
    """

    def __init__(self, gravity: np.ndarray = GRAVITY) -> None:
        self.gravity = np.asarray(gravity, dtype=float).copy()

    def compute(self, state: HandState, step: object) -> LinearEquality:
        """The six rows over x (:class:`~handqp.wholehand_variables.WholeHandVariables`)."""
        step = cast("WholeHandStep", step)
        var = step.variables
        A = np.zeros((6, var.n))
        A[:, var.forces] = -step.grasp_matrix  # (6, 3 m): [I ..; [rho_i]x ..]
        A[:3, var.acceleration] = step.cube_mass * np.eye(3)
        A[3:, var.angular_acceleration] = step.cube_inertia
        if var.table:
            A[2, var.table_force] = -1.0
        omega = step.cube_angular_velocity
        b = np.concatenate(
            [step.cube_mass * self.gravity, -cross(omega, step.cube_inertia @ omega)]
        )
        return LinearEquality(A, b)
