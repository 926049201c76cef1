r"""Constraints: linear rows on the torque offset u (tau = h + u).

A constraint returns ``LinearConstraint(G, h, lb, ub)`` meaning

.. math:: G u \le h, \qquad lb \le u \le ub.

Rows that can conflict with each other (joint limits vs torque limits, a minimum
squeeze vs torque limits) are soft: :math:`G_j u - s \le h_j`, :math:`s \ge 0`, with
the penalty ``slack_weight * ||s||^2`` in the objective, so the QP is never infeasible.
"""

from handqp.constraints.constraint import Constraint, LinearConstraint
from handqp.constraints.friction_cone import FrictionCone, tangent_basis
from handqp.constraints.joint_limit import JointLimit
from handqp.constraints.torque_limit import TorqueLimit

__all__ = [
    "Constraint",
    "FrictionCone",
    "JointLimit",
    "LinearConstraint",
    "TorqueLimit",
    "tangent_basis",
]
