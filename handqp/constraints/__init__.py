r"""Constraints: linear rows on the torque offset u (tau = h + u).

A constraint returns ``LinearConstraint(G, h, lb, ub)`` meaning

.. math:: G u \le h, \qquad lb \le u \le ub.

Rows that can conflict with each other (joint limits vs torque limits, a minimum
squeeze vs torque limits) are soft: :math:`G_j u - s \le h_j`, :math:`s \ge 0`, with
the penalty ``slack_weight * ||s||^2`` in the objective, so the QP is never infeasible.

The whole-hand QP's constraints (:class:`CubeDynamics`, :class:`ContactKinematics`:
equalities ``A x = b``; :class:`ContactForceCone`, :class:`DynamicTorqueLimit`,
:class:`JointAccelerationLimit`, :class:`TableSupport`: rows ``G x <= h``) act on its
own decision vector x (:class:`~handqp.wholehand_variables.WholeHandVariables`), whose
slack variables are part of x.
"""

from handqp.constraints.constraint import Constraint, LinearConstraint
from handqp.constraints.contact_force_cone import ContactForceCone
from handqp.constraints.contact_kinematics import ContactKinematics
from handqp.constraints.cube_dynamics import CubeDynamics
from handqp.constraints.dynamic_torque_limit import DynamicTorqueLimit
from handqp.constraints.equality_constraint import EqualityConstraint, LinearEquality
from handqp.constraints.friction_cone import FrictionCone, tangent_basis
from handqp.constraints.joint_acceleration_limit import JointAccelerationLimit
from handqp.constraints.joint_limit import JointLimit
from handqp.constraints.table_support import TableSupport
from handqp.constraints.torque_limit import TorqueLimit

__all__ = [
    "Constraint",
    "ContactForceCone",
    "ContactKinematics",
    "CubeDynamics",
    "DynamicTorqueLimit",
    "EqualityConstraint",
    "FrictionCone",
    "JointAccelerationLimit",
    "JointLimit",
    "LinearConstraint",
    "LinearEquality",
    "TableSupport",
    "TorqueLimit",
    "tangent_basis",
]
