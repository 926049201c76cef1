r"""ContactForceCone: friction pyramid and normal-force bounds on force variables."""

from __future__ import annotations

from typing import TYPE_CHECKING, cast

import numpy as np

from handqp.constraints.constraint import Constraint, LinearConstraint
from handqp.constraints.friction_cone import FrictionCone

if TYPE_CHECKING:
    from handqp.hand_state import HandState
    from handqp.tasks.contact_map import ContactMap
    from handqp.wholehand_variables import WholeHandStep

__all__ = ["ContactForceCone"]


class ContactForceCone(Constraint):
    r"""Keep each contact force variable f_i in its friction pyramid (whole-hand QP).

    The rows of :class:`~handqp.constraints.FrictionCone` (same pyramid, same slope
    :math:`\mu' = \text{margin}\,\mu\cos(\pi/k)`), written on the force variables of x
    instead of f = D u, with finger i's slack :math:`s_{c,i} \ge 0` [N]:

    .. math::

        d_j \cdot f_i - \mu' n_i \cdot f_i - s_{c,i} \le 0, \qquad
        f_{min} - s_{c,i} \le n_i \cdot f_i \le f_{max} + s_{c,i}.

    The slack is penalised by ``slack_weight`` :math:`\|s_c\|^2` [1/N^2], so a squeeze
    the torque limits cannot give costs slack, not feasibility.

    Args:
        friction: Coulomb friction coefficient mu of the tip-cube pair.
        n_faces: number of pyramid faces k >= 3.
        f_min, f_max: normal-force bounds [N].
        margin: factor in (0, 1] on the pyramid's slope.
        slack_weight: penalty on the slack [1/N^2].
    """

    slack_block = "contact_slack"
    """The slack variables of the rows (:class:`~handqp.wholehand_variables.WholeHandVariables`)."""

    def __init__(
        self,
        friction: float = 0.5,
        n_faces: int = 4,
        f_min: float = 0.3,
        f_max: float = 5.0,
        margin: float = 1.0,
        slack_weight: float = 1e3,
    ) -> None:
        super().__init__(soft=True, slack_weight=slack_weight)
        self.cone = FrictionCone(
            friction=friction, n_faces=n_faces, f_min=f_min, f_max=f_max, margin=margin
        )

    def compute(
        self, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> LinearConstraint:
        """(n_faces + 2) rows per finger over x; the slacks' bounds s_c >= 0."""
        step = cast("WholeHandStep", command)
        var = step.variables
        C, b = self.cone.force_rows(step.contact_normals)
        k = C.shape[1]
        m = var.n_fingers
        G = np.zeros((m * k, var.n))
        h = np.tile(b, m)
        for i in range(m):
            G[i * k : (i + 1) * k, var.force(i)] = C[i]
            G[i * k : (i + 1) * k, var.contact_slack.start + i] = -1.0
        lb = np.full(var.n, -np.inf)
        lb[var.contact_slack] = 0.0
        return LinearConstraint(G, h, lb=lb)
