r"""FingertipTask: the seed's Cartesian command term :math:`w \|J_i u - F_i\|^2`."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from handqp.errors import InvalidInput
from handqp.tasks.task import Task

if TYPE_CHECKING:
    from handqp.hand_state import HandState
    from handqp.tasks.contact_map import ContactMap

__all__ = ["FingertipTask"]


class FingertipTask(Task):
    r"""Track the Cartesian command F_i of one finger: A = J_i, e = F_i.

    .. math:: w \, \|J_i u - F_i\|^2

    Summed over all fingers with unit weights and a :class:`DampingTask`, its
    minimiser is the seed's damped pseudo-inverse
    :math:`u = J^T (J J^T + \lambda I)^{-1} F`.

    Args:
        finger: index of the finger (row of ``command.forces``).
        weight: task weight w.
    """

    def __init__(self, finger: int, weight: float = 1.0) -> None:
        super().__init__(weight)
        if int(finger) != finger or finger < 0:
            raise InvalidInput(f"finger must be a non-negative integer, got {finger!r}")
        self.finger = int(finger)

    def compute_error(
        self, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> np.ndarray:
        """The command F_i, shape (3,) (the seed's units: a scaled tip displacement)."""
        forces = np.asarray(command.forces, dtype=float)  # type: ignore[attr-defined]
        return forces[self.finger]

    def compute_jacobian(
        self, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> np.ndarray:
        """The tip Jacobian J_i, shape (3, nv) [m/rad]."""
        return state.tip_jacobians[self.finger]

    def __repr__(self) -> str:
        return f"FingertipTask(finger={self.finger}, weight={self.weight})"
