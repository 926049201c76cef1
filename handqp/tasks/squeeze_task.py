r"""SqueezeTask: each contact force toward a target squeeze along its face normal."""

from __future__ import annotations

from typing import TYPE_CHECKING, cast

import numpy as np

from handqp.tasks.task import Objective, Task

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
    contact points (``WholeHandStep.grasp_matrix``). N projects onto the internal
    forces, those that exert no net wrench on the cube: the task chooses how hard the
    grasp squeezes and leaves the net wrench, hence the cube's acceleration, to the
    :class:`~handqp.tasks.ObjectAccelerationTask`.

    Args:
        weight: w [1/N^2].
    """

    _projection: tuple[WholeHandStep, np.ndarray] | None = None

    def n_variables(self, state: HandState, command: object) -> int:
        """The whole-hand vector's length."""
        return command.variables.n  # type: ignore[attr-defined]

    def compute_objective(
        self, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> Objective:
        """The base's objective, N computed once for both of its factors."""
        step = cast("WholeHandStep", command)
        self._projection = (step, internal_projection(step))
        try:
            return super().compute_objective(state, command, contacts)
        finally:
            self._projection = None

    def _internal(self, step: WholeHandStep) -> np.ndarray:
        cached = self._projection
        if cached is not None and cached[0] is step:
            return cached[1]
        return internal_projection(step)

    def compute_error(
        self, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> np.ndarray:
        """N f*, shape (3 m,) [N]."""
        step = cast("WholeHandStep", command)
        target = (step.squeeze[:, None] * step.contact_normals).ravel()
        return self._internal(step) @ target

    def compute_jacobian(
        self, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> np.ndarray:
        """N on the f block, shape (3 m, n)."""
        step = cast("WholeHandStep", command)
        var = step.variables
        A = np.zeros((3 * var.n_fingers, var.n))
        A[:, var.forces] = self._internal(step)
        return A


def internal_projection(step: WholeHandStep) -> np.ndarray:
    """N = I - G^+ G, the projection of the stacked contact forces onto the internal
    forces (null space of the step's grasp matrix G), shape (3 m, 3 m).

    G^+ = G^T (G G^T)^-1 when G has full row rank (three or more contacts not on one
    line), else the SVD pseudo-inverse.
    """
    G = step.grasp_matrix
    try:
        projection = G.T @ np.linalg.solve(G @ G.T, G)
    except np.linalg.LinAlgError:
        projection = np.linalg.pinv(G) @ G
    return np.eye(G.shape[1]) - projection
