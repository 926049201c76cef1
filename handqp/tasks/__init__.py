r"""Tasks: soft objectives on the torque offset u (tau = h + u).

A task gives an error e and a Jacobian A over u; the base class turns its weighted
least-squares cost into a quadratic objective once:

.. math::

    w \, \|A u - e\|^2 \;\to\; \mathrm{Objective}(H = 2 w A^T A,\; c = -2 w A^T e),
    \qquad \tfrac12 u^T H u + c^T u.

Tasks on contact forces use the quasi-static contact map f = D u
(:class:`ContactMap`). The whole-hand QP's tasks (:class:`ObjectAccelerationTask`,
:class:`SqueezeTask`, :class:`RegularizationTask`) act on its own decision vector x
(:class:`~handqp.wholehand_variables.WholeHandVariables`) instead of u, in the same form.
"""

from handqp.tasks.contact_force_task import ContactForceTask
from handqp.tasks.contact_map import ContactMap, contact_blocks
from handqp.tasks.damping_task import DampingTask
from handqp.tasks.fingertip_task import FingertipTask
from handqp.tasks.object_acceleration_task import ObjectAccelerationTask
from handqp.tasks.object_wrench_task import ObjectWrenchTask, grasp_matrix
from handqp.tasks.posture_task import PostureTask
from handqp.tasks.regularization_task import RegularizationTask
from handqp.tasks.squeeze_task import SqueezeTask
from handqp.tasks.task import IdentityTask, Objective, Task

__all__ = [
    "ContactForceTask",
    "ContactMap",
    "DampingTask",
    "FingertipTask",
    "IdentityTask",
    "ObjectAccelerationTask",
    "ObjectWrenchTask",
    "Objective",
    "PostureTask",
    "RegularizationTask",
    "SqueezeTask",
    "Task",
    "contact_blocks",
    "grasp_matrix",
]
