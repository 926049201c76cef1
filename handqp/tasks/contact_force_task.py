r"""ContactForceTask: regularise the tip forces, :math:`w \|D u\|^2`."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from handqp.errors import InvalidInput
from handqp.tasks.task import Task

if TYPE_CHECKING:
    from handqp.hand_state import HandState
    from handqp.tasks.contact_map import ContactMap

__all__ = ["ContactForceTask"]


class ContactForceTask(Task):
    r"""Keep the contact forces small: A = D, e = 0, i.e. :math:`w \sum_i \|f_i\|^2` [N^2].

    Active only with a non-empty contact map (f = D u,
    :class:`~handqp.tasks.contact_map.ContactMap`).

    Args:
        weight: task weight w.
    """

    def __init__(self, weight: float = 1e-3) -> None:
        super().__init__(weight)

    def is_active(self, command: object, contacts: ContactMap | None = None) -> bool:
        """Active with a positive weight and at least one contact."""
        return self.weight > 0.0 and contacts is not None and contacts.n_contacts > 0

    def compute_error(
        self, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> np.ndarray:
        """Zero, shape (3k,)."""
        if contacts is None:
            raise InvalidInput("ContactForceTask needs a ContactMap")
        return np.zeros(contacts.matrix.shape[0])

    def compute_jacobian(
        self, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> np.ndarray:
        """The contact map D, shape (3k, nv)."""
        if contacts is None:
            raise InvalidInput("ContactForceTask needs a ContactMap")
        return contacts.matrix
