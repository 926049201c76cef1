r"""ContactForceCone: friction pyramid and normal-force bounds on force variables."""

from __future__ import annotations

from typing import TYPE_CHECKING, cast

import numpy as np

from handqp.compiled import kernel
from handqp.constraints.constraint import Constraint, LinearConstraint
from handqp.constraints.friction_cone import FrictionCone, pyramid_row
from handqp.constraints.slack import add_slack
from handqp.rrc.world import TIP_CUBE_FRICTION
from handqp.wholehand_variables import CONTACT_SLACK, FORCES

if TYPE_CHECKING:
    from handqp.hand_state import HandState
    from handqp.tasks.contact_map import ContactMap
    from handqp.wholehand_variables import WholeHandStep

__all__ = ["ContactForceCone", "force_cone_rows"]


@kernel(error_model="numpy")
def force_cone_rows(
    G: np.ndarray,
    h: np.ndarray,
    row: int,
    offsets: np.ndarray,
    normals: np.ndarray,
    cos: np.ndarray,
    sin: np.ndarray,
    slope: float,
    f_min: float,
    f_max: float,
) -> None:
    """:class:`ContactForceCone`'s rows on the force variables, without their slack
    columns (:func:`~handqp.constraints.slack.add_slack` adds those), into G[row:row + m
    (n_faces + 2)] (zero elsewhere in those rows beforehand) and h: per finger i the
    :func:`~handqp.constraints.friction_cone.pyramid_row` rows of ``normals[i]``."""
    n_rows = cos.shape[0] + 2
    for i in range(normals.shape[0]):
        x, y, z = normals[i, 0], normals[i, 1], normals[i, 2]
        column = offsets[FORCES] + 3 * i
        for r in range(n_rows):
            k = row + i * n_rows + r
            G[k, column], G[k, column + 1], G[k, column + 2] = pyramid_row(
                r, x, y, z, cos, sin, slope
            )
            h[k] = 0.0
        h[row + i * n_rows + n_rows - 2] = -f_min
        h[row + i * n_rows + n_rows - 1] = f_max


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

    _slack_index: np.ndarray | None = None
    slack_block = "contact_slack"
    """The slack variables of the rows (:class:`~handqp.wholehand_variables.WholeHandVariables`)."""

    def __init__(
        self,
        friction: float = TIP_CUBE_FRICTION,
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
        cone = self.cone
        n_rows = cone.n_faces + 2
        G = np.zeros((var.n_fingers * n_rows, var.n))
        h = np.empty(G.shape[0])
        cos, sin = cone.face_angles
        force_cone_rows(
            G,
            h,
            0,
            var.offsets,
            np.ascontiguousarray(step.contact_normals, dtype=float),
            cos,
            sin,
            cone.slope if step.friction is None else cone.slope_at(step.friction),
            cone.f_min,
            cone.f_max,
        )
        lb, ub = np.full(var.n, -np.inf), np.full(var.n, np.inf)
        add_slack(
            0,
            self.slack_index(var.n_fingers),
            int(var.offsets[CONTACT_SLACK]),
            var.n_fingers,
            self.slack_weight,
            np.zeros((var.n, var.n)),
            G,
            lb,
            ub,
        )
        return LinearConstraint(G, h, lb=lb)

    def slack_index(self, n_fingers: int) -> np.ndarray:
        """Each row's slack: finger i's rows share s_c,i (int64, m (n_faces + 2))."""
        index = self._slack_index
        if index is None or index.shape[0] != n_fingers * (self.cone.n_faces + 2):
            index = np.repeat(np.arange(n_fingers, dtype=np.int64), self.cone.n_faces + 2)
            self._slack_index = index
        return index
