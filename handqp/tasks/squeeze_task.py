r"""SqueezeTask: each contact force toward a target squeeze along its face normal."""

from __future__ import annotations

from typing import TYPE_CHECKING, cast

import numpy as np

from handqp.compiled import kernel
from handqp.linalg import cholesky, cholesky_solve
from handqp.tasks.task import Objective, Task
from handqp.wholehand_variables import FORCES

if TYPE_CHECKING:
    from handqp.hand_state import HandState
    from handqp.tasks.contact_map import ContactMap
    from handqp.wholehand_variables import WholeHandStep

__all__ = [
    "SqueezeTask",
    "add_squeeze_objective",
    "internal_projection",
    "write_internal_projection",
]


@kernel
def write_internal_projection(grasp: np.ndarray, out: np.ndarray) -> None:
    """:func:`internal_projection` of the grasp matrix G (6, 3 m) into out (3 m, 3 m):
    G^+ = G^T (G G^T)^-1 when G G^T is numerically positive definite, else the SVD
    pseudo-inverse."""
    k = grasp.shape[1]
    gram = grasp @ grasp.T
    L = np.empty((6, 6))
    if cholesky(gram, L):
        solved = grasp.copy()
        cholesky_solve(L, solved)  # (G G^T)^-1 G
        projection = grasp.T @ solved
    else:
        projection = np.linalg.pinv(grasp) @ grasp
    for a in range(k):
        for b in range(k):
            out[a, b] = (1.0 if a == b else 0.0) - projection[a, b]


@kernel
def add_squeeze_objective(
    H: np.ndarray,
    c: np.ndarray,
    offsets: np.ndarray,
    weight: float,
    grasp: np.ndarray,
    normals: np.ndarray,
    squeeze: np.ndarray,
) -> None:
    """Add :class:`SqueezeTask`'s objective to H (n, n) and c (n,): with N the internal
    projection of G and f* the stacked s_i n_i, 2 w N on the force block and -2 w N f*
    (N is symmetric and idempotent: N^T N = N)."""
    k = grasp.shape[1]
    N = np.empty((k, k))
    write_internal_projection(grasp, N)
    forces = offsets[FORCES]
    for a in range(k):
        target = 0.0
        for b in range(k):
            H[forces + a, forces + b] += 2.0 * weight * N[a, b]
            target += N[a, b] * squeeze[b // 3] * normals[b // 3, b % 3]
        c[forces + a] -= 2.0 * weight * target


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

    def n_variables(self, state: HandState, command: object) -> int:
        """The whole-hand vector's length."""
        return command.variables.n  # type: ignore[attr-defined]

    def active_objective(
        self, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> Objective:
        """The objective by :func:`add_squeeze_objective` on zeros."""
        step = cast("WholeHandStep", command)
        n = step.variables.n
        objective = Objective(np.zeros((n, n)), np.zeros(n))
        add_squeeze_objective(
            objective.H,
            objective.c,
            step.variables.offsets,
            self.weight,
            np.ascontiguousarray(step.grasp_matrix, dtype=float),
            np.ascontiguousarray(step.contact_normals, dtype=float),
            np.ascontiguousarray(step.squeeze, dtype=float),
        )
        return objective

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
    forces (null space of the step's grasp matrix G), shape (3 m, 3 m).

    G^+ = G^T (G G^T)^-1 when G has full row rank (three or more contacts not on one
    line), else the SVD pseudo-inverse.
    """
    grasp = np.ascontiguousarray(step.grasp_matrix, dtype=float)
    out = np.empty((grasp.shape[1], grasp.shape[1]))
    write_internal_projection(grasp, out)
    return out
