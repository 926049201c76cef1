r"""SqueezeTask: each contact force toward a target squeeze along its face normal."""

from __future__ import annotations

from typing import TYPE_CHECKING, cast

import numpy as np

from handqp.tasks.object_wrench_task import grasp_matrix
from handqp.tasks.task import Task

if TYPE_CHECKING:
    from handqp.hand_state import HandState
    from handqp.tasks.contact_map import ContactMap
    from handqp.wholehand_variables import WholeHandStep

__all__ = ["SqueezeTask", "internal_projection"]


class SqueezeTask(Task):
    r"""Pull the internal contact forces toward the squeeze (whole-hand QP, over x):

    .. math:: w \|N (f - f^*)\|^2, \qquad f^*_i = s_i n_i, \qquad N = I - G^+ G

    f_i [N] is tip i's force on the cube, n_i the inward face normal, s_i the step's
    target normal force (``WholeHandStep.squeeze``) [N] and G the grasp matrix at the
    contact points (:func:`~handqp.tasks.grasp_matrix`). N projects onto the internal
    forces, those that exert no net wrench on the cube: the task chooses how hard the
    grasp squeezes and leaves the net wrench, hence the cube's acceleration, to the
    :class:`~handqp.tasks.ObjectAccelerationTask`.

    Args:
        weight: w [1/N^2].
    """

    def n_variables(self, state: HandState, command: object) -> int:
        """The whole-hand vector's length."""
        return command.variables.n  # type: ignore[attr-defined]

    def compute_error(
        self, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> np.ndarray:
        """N f*, shape (3 m,) [N]."""
        step = cast("WholeHandStep", command)
        target = (step.squeeze[:, None] * step.contact_normals).ravel()
        return internal_projection(step) @ target

    def compute_jacobian(
        self, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> np.ndarray:
        """N on the f block, shape (3 m, n)."""
        step = cast("WholeHandStep", command)
        var = step.variables
        A = np.zeros((3 * var.n_fingers, var.n))
        A[:, var.forces] = internal_projection(step)
        return A


def internal_projection(step: WholeHandStep) -> np.ndarray:
    """N = I - G^+ G, the projection of the stacked contact forces onto the internal
    forces (null space of the grasp matrix at the contact points), shape (3 m, 3 m)."""
    G = grasp_matrix(step.contact_points, step.cube_position)
    return np.eye(G.shape[1]) - np.linalg.pinv(G) @ G
