r"""ObjectWrenchTask: make the tip forces produce the object's desired wrench."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from handqp.compiled import kernel
from handqp.errors import InvalidInput
from handqp.rrc.world import CUBE_MASS
from handqp.tasks.task import Task, check_weight

if TYPE_CHECKING:
    from handqp.hand_state import HandState
    from handqp.tasks.contact_map import ContactMap

__all__ = ["ObjectWrenchTask", "grasp_matrix", "write_grasp_matrix"]

GRAVITY = np.array([0.0, 0.0, -9.81])  # [m/s^2]


@kernel
def write_grasp_matrix(points: np.ndarray, center: np.ndarray, G: np.ndarray) -> None:
    """Write the grasp matrix of :func:`grasp_matrix` into G, shape (6, 3 k)."""
    G[:] = 0.0
    for i in range(points.shape[0]):
        x = points[i, 0] - center[0]
        y = points[i, 1] - center[1]
        z = points[i, 2] - center[2]
        col = 3 * i
        for r in range(3):
            G[r, col + r] = 1.0
        G[3, col + 1], G[3, col + 2] = -z, y
        G[4, col], G[4, col + 2] = z, -x
        G[5, col], G[5, col + 1] = -y, x


def grasp_matrix(points: np.ndarray, center: np.ndarray) -> np.ndarray:
    r"""Grasp matrix :math:`G = [I \dots I; [p_1 - c]_\times \dots [p_k - c]_\times]`, (6, 3k).

    Args:
        points: contact points p_i in the world, shape (k, 3) [m].
        center: object centre c, shape (3,) [m].
    """
    points = np.ascontiguousarray(points, dtype=float).reshape(-1, 3)
    G = np.empty((6, 3 * points.shape[0]))
    write_grasp_matrix(points, np.ascontiguousarray(center, dtype=float), G)
    return G


class ObjectWrenchTask(Task):
    r"""Track the object wrench: :math:`w \|G D u - w_{des}\|^2`.

    G is the grasp matrix at the contact points (:func:`grasp_matrix`), D the contact
    map (f = D u, :class:`~handqp.tasks.contact_map.ContactMap`) and

    .. math:: w_{des} = [m_o (a_{ref} - g); 0]

    the force [N] and torque [N m] about the object centre that give it the reference
    acceleration a_ref [m/s^2] (``command.object_acceleration``) against gravity g.
    Active only with a contact map and ``command.cube_position``.

    Args:
        weight: task weight w.
        object_mass: m_o [kg] (0.094, the RRC cube).
        gravity: g, shape (3,) [m/s^2].
    """

    def __init__(
        self,
        weight: float = 1.0,
        object_mass: float = CUBE_MASS,
        gravity: np.ndarray | None = None,
    ) -> None:
        super().__init__(weight)
        self.object_mass = check_weight(object_mass, "object_mass")
        self.gravity = GRAVITY.copy() if gravity is None else np.asarray(gravity, dtype=float)
        if self.gravity.shape != (3,):
            raise InvalidInput(f"gravity must have shape (3,), got {self.gravity.shape}")

    def is_active(self, command: object, contacts: ContactMap | None = None) -> bool:
        """Active with a positive weight, contacts and a cube position."""
        return (
            self.weight > 0.0
            and contacts is not None
            and contacts.n_contacts > 0
            and getattr(command, "cube_position", None) is not None
        )

    def desired_wrench(self, command: object) -> np.ndarray:
        """w_des = [m_o (a_ref - g); 0], shape (6,) [N, N m]."""
        accel = np.asarray(getattr(command, "object_acceleration", np.zeros(3)), dtype=float)
        wrench = np.zeros(6)
        wrench[:3] = self.object_mass * (accel - self.gravity)
        return wrench

    def compute_error(
        self, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> np.ndarray:
        """The desired wrench w_des, shape (6,)."""
        return self.desired_wrench(command)

    def compute_jacobian(
        self, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> np.ndarray:
        """G D, shape (6, nv)."""
        if contacts is None:
            raise InvalidInput("ObjectWrenchTask needs a ContactMap")
        points = contacts.points
        if points is None:
            points = state.tip_positions[list(contacts.fingers)]
        center = np.asarray(command.cube_position, dtype=float)  # type: ignore[attr-defined,type-var]
        return grasp_matrix(points, center) @ contacts.matrix
