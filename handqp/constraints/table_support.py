r"""TableSupport: the table can push the cube up, never pull it down."""

from __future__ import annotations

from typing import TYPE_CHECKING, cast

import numpy as np

from handqp.compiled import kernel
from handqp.constraints.constraint import Constraint, LinearConstraint
from handqp.wholehand_variables import ACCELERATION, CONTACT_SLACK, TABLE

if TYPE_CHECKING:
    from handqp.hand_state import HandState
    from handqp.tasks.contact_map import ContactMap
    from handqp.wholehand_variables import WholeHandStep

__all__ = ["TableSupport", "table_bounds"]


@kernel
def table_bounds(lb: np.ndarray, offsets: np.ndarray) -> None:
    """:class:`TableSupport`'s bounds into lb: 0 <= f_t and 0 <= a_z while f_t is a
    variable (``offsets``: :attr:`WholeHandVariables.offsets`), nothing otherwise."""
    if offsets[CONTACT_SLACK] > offsets[TABLE]:
        lb[offsets[TABLE]] = 0.0
        lb[offsets[ACCELERATION] + 2] = 0.0


class TableSupport(Constraint):
    r"""A unilateral vertical support force on the cube, and a floor it cannot cross:

    .. math:: f_t \ge 0 \;[N], \qquad a_z \ge 0 \;[m/s^2].

    The whole-hand QP has the variable f_t only while the cube is at the floor
    (:attr:`~handqp.wholehand_variables.WholeHandVariables.table`); there
    :class:`~handqp.constraints.CubeDynamics` adds it to the vertical force balance.
    Otherwise the constraint has no rows and no bounds.
    """

    def compute(
        self, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> LinearConstraint:
        """The bounds 0 <= f_t and 0 <= a_z (none without the table force)."""
        step = cast("WholeHandStep", command)
        var = step.variables
        lb = np.full(var.n, -np.inf)
        table_bounds(lb, var.offsets)
        return LinearConstraint(np.zeros((0, var.n)), np.zeros(0), lb=lb)
