r"""CubeDynamics: the grasped cube's Newton-Euler equations as equality rows."""

from __future__ import annotations

from typing import TYPE_CHECKING, cast

import numpy as np

from handqp.compiled import kernel
from handqp.constraints.equality_constraint import EqualityConstraint, LinearEquality
from handqp.tasks.object_wrench_task import GRAVITY
from handqp.wholehand_variables import ACCELERATION, ANGULAR, CONTACT_SLACK, FORCES, TABLE

if TYPE_CHECKING:
    from handqp.hand_state import HandState
    from handqp.wholehand_variables import WholeHandStep

__all__ = ["CubeDynamics", "cube_dynamics_rows"]


@kernel
def cube_dynamics_rows(
    A: np.ndarray,
    b: np.ndarray,
    row: int,
    offsets: np.ndarray,
    grasp: np.ndarray,
    mass: float,
    inertia: np.ndarray,
    omega: np.ndarray,
    gravity: np.ndarray,
) -> None:
    """:class:`CubeDynamics`' six rows into A[row:row + 6] (zero elsewhere in those rows
    beforehand) and b[row:row + 6]; ``offsets``: :attr:`WholeHandVariables.offsets`,
    ``grasp``: G at the contact points (6, 3 m), ``inertia``: I_c (world)."""
    forces = offsets[FORCES]
    for r in range(6):
        for k in range(grasp.shape[1]):
            A[row + r, forces + k] = -grasp[r, k]
    for r in range(3):
        A[row + r, offsets[ACCELERATION] + r] = mass
        for k in range(3):
            A[row + 3 + r, offsets[ANGULAR] + k] = inertia[r, k]
    if offsets[CONTACT_SLACK] > offsets[TABLE]:
        A[row + 2, offsets[TABLE]] = -1.0
    l0 = inertia[0, 0] * omega[0] + inertia[0, 1] * omega[1] + inertia[0, 2] * omega[2]
    l1 = inertia[1, 0] * omega[0] + inertia[1, 1] * omega[1] + inertia[1, 2] * omega[2]
    l2 = inertia[2, 0] * omega[0] + inertia[2, 1] * omega[1] + inertia[2, 2] * omega[2]
    for r in range(3):
        b[row + r] = mass * gravity[r]
    b[row + 3] = -(omega[1] * l2 - omega[2] * l1)
    b[row + 4] = -(omega[2] * l0 - omega[0] * l2)
    b[row + 5] = -(omega[0] * l1 - omega[1] * l0)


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
        b = np.empty(6)
        cube_dynamics_rows(
            A,
            b,
            0,
            var.offsets,
            np.ascontiguousarray(step.grasp_matrix),
            float(step.cube_mass),
            np.ascontiguousarray(step.cube_inertia, dtype=float),
            np.ascontiguousarray(step.cube_angular_velocity, dtype=float),
            self.gravity,
        )
        return LinearEquality(A, b)
