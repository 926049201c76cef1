"""DefaultQP: the settings of the default QP's tasks and constraints, for its kernels.

The compiled step (:func:`~handqp.solvers.qp_step.solve_step`) reads the settings of
the fingertip, damping and posture tasks, the joint limit, the friction cone, the
torque limit, the contact map and the solver by name from one structure,
:class:`CompiledSettings` (a numba structref: one argument, its fields typed once).
:class:`DefaultQP` reads them from those objects into a :class:`DefaultQPSettings` and
builds its :class:`CompiledSettings`, again only when a setting changed (it compares
the settings' values at every step: an explicit cache, with nothing to invalidate by
hand).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from operator import attrgetter
from typing import TYPE_CHECKING

import numpy as np
from numba.core import types
from numba.experimental import structref

from handqp.compiled import kernel
from handqp.errors import InvalidInput
from handqp.solvers.goldfarb_idnani import TOL
from handqp.tasks.contact_map import SINGULAR_DAMPING, SINGULAR_THRESHOLD

if TYPE_CHECKING:
    from handqp.constraints.friction_cone import FrictionCone
    from handqp.constraints.joint_limit import JointLimit
    from handqp.constraints.torque_limit import TorqueLimit
    from handqp.hand_model import HandModel
    from handqp.solvers.goldfarb_idnani import GoldfarbIdnaniBackend
    from handqp.tasks.damping_task import DampingTask
    from handqp.tasks.fingertip_task import FingertipTask
    from handqp.tasks.posture_task import PostureTask

__all__ = ["CompiledSettings", "DefaultQP", "DefaultQPSettings"]

_TIP_SETTINGS = attrgetter("weight", "metric", "damping")


@dataclass(frozen=True)
class DefaultQPSettings:
    """The settings of the default QP's kernels (:func:`~handqp.solvers.qp_step.assemble`
    and the solve), by the names the compiled code reads.

    Attributes:
        tip_weights: weight w_i of each :class:`~handqp.tasks.FingertipTask`, (m,).
        joint_finger: the finger of each joint, (nv,) int64.
        joint_metric: the fingertip tasks' metric is the joint one (else Cartesian).
        tip_damping: the fingertip tasks' lambda.
        damping_weight, posture_weight: the damping and posture tasks' weights.
        c_pos, c_vel, limit_table: the :class:`~handqp.constraints.JointLimit`'s
            ``constants``; joint_slack_weight: its slack weight [1/(N m)^2].
        tau_max: the torque limits, (nv,) [N m].
        face_cos, face_sin, slope, f_min, f_max: the
            :class:`~handqp.constraints.FrictionCone`'s faces, mu' and normal-force
            bounds [N]; friction_slack_weight: its slack weight [1/N^2].
        contact_damping, singular_threshold, singular_damping: the contact map's
            eps_0 [m^2], sigma_0 and eps_sing.
        tol, max_iter: the solver's relative tolerance and iteration cap (0: automatic),
            :class:`~handqp.solvers.goldfarb_idnani.GoldfarbIdnaniBackend`'s.
    """

    tip_weights: np.ndarray
    joint_finger: np.ndarray
    joint_metric: bool
    tip_damping: float
    damping_weight: float
    posture_weight: float
    c_pos: float
    c_vel: float
    limit_table: np.ndarray
    joint_slack_weight: float
    tau_max: np.ndarray
    face_cos: np.ndarray
    face_sin: np.ndarray
    slope: float
    f_min: float
    f_max: float
    friction_slack_weight: float
    contact_damping: float
    singular_threshold: float
    singular_damping: float
    tol: float
    max_iter: int

    def compiled(self) -> CompiledSettings:
        """These settings as the compiled step takes them."""
        return _new_compiled_settings(*[getattr(self, f.name) for f in fields(self)])


@structref.register
class CompiledSettingsType(types.StructRef):
    """The numba type of :class:`CompiledSettings`."""

    def preprocess_fields(self, fields: tuple) -> tuple:
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class CompiledSettings(structref.StructRefProxy):
    """A :class:`DefaultQPSettings` as compiled code reads it: a numba structref whose
    fields are the settings' (``settings.f_min`` in a kernel). Build it with
    :meth:`DefaultQPSettings.compiled`."""


structref.define_proxy(
    CompiledSettings, CompiledSettingsType, [f.name for f in fields(DefaultQPSettings)]
)


@kernel
def _new_compiled_settings(*values: object) -> CompiledSettings:
    """The :class:`CompiledSettings` of the fields' values, in order (compiled once per
    installation, as every kernel)."""
    return CompiledSettings(*values)


class DefaultQP:
    """The default tasks and constraints of a hand whose fingers share no joint.

    Args:
        hand: the hand; its fingers must have disjoint joint sets covering every joint
            (:meth:`supports`).
        fingertip_tasks: one per finger, in finger order, with one metric and damping.
        damping_task, posture_task, joint_limit, friction_cone, torque_limit: the rest
            of the default set (their settings are read at every step).
        contact_damping: eps_0 of the contact map [m^2].
        solver: the backend whose ``tol`` and ``max_iter`` the compiled step uses (read
            at every step; None: :data:`~handqp.solvers.goldfarb_idnani.TOL` and 0).
    """

    def __init__(
        self,
        hand: HandModel,
        fingertip_tasks: list[FingertipTask],
        damping_task: DampingTask,
        posture_task: PostureTask,
        joint_limit: JointLimit,
        friction_cone: FrictionCone,
        torque_limit: TorqueLimit,
        contact_damping: float,
        solver: GoldfarbIdnaniBackend | None = None,
    ) -> None:
        if not self.supports(hand):
            raise InvalidInput("DefaultQP needs disjoint fingers covering all joints")
        if [t.finger for t in fingertip_tasks] != list(range(hand.n_fingers)):
            raise InvalidInput("DefaultQP needs one FingertipTask per finger, in finger order")
        self.joint_finger = np.empty(hand.nv, dtype=np.int64)
        for i, joints in enumerate(hand.finger_joints):
            self.joint_finger[joints] = i
        self.fingertip_tasks = fingertip_tasks
        self.damping_task = damping_task
        self.posture_task = posture_task
        self.joint_limit = joint_limit
        self.friction_cone = friction_cone
        self.torque_limit = torque_limit
        self.contact_damping = contact_damping
        self.solver = solver
        self._cached: tuple = (None, None)  # (key, compiled settings)

    @staticmethod
    def supports(hand: HandModel) -> bool:
        """True when the fingers have disjoint joint sets covering all joints."""
        all_joints = np.concatenate(hand.finger_joints)
        return np.unique(all_joints).size == all_joints.size == hand.nv

    def _key(self) -> list:
        """The settings' values that the compiled settings derive from."""
        cone = self.friction_cone
        joint_limit = self.joint_limit
        return [
            *map(_TIP_SETTINGS, self.fingertip_tasks),
            self.damping_task.weight,
            self.posture_task.weight,
            joint_limit.constants,
            joint_limit.slack_weight,
            cone.friction,
            cone.margin,
            cone.n_faces,
            cone.f_min,
            cone.f_max,
            cone.slack_weight,
            self.contact_damping,
            None if self.solver is None else self.solver.tol,
            None if self.solver is None else self.solver.max_iter,
        ]

    def _solver_settings(self) -> tuple[float, int]:
        """(tol, max_iter) of the solver."""
        if self.solver is None:
            return TOL, 0
        return self.solver.tol, self.solver.max_iter

    def compiled(self) -> CompiledSettings:
        """The :class:`CompiledSettings` of :meth:`settings`, rebuilt only when a
        setting changed."""
        key = self._key()
        if self._cached[0] != key:
            self._cached = (key, self.settings().compiled())
        return self._cached[1]

    def settings(self) -> DefaultQPSettings:
        """The settings read from the tasks and constraints now.

        Raises:
            InvalidInput: the fingertip tasks differ in metric or damping.
        """
        tasks = self.fingertip_tasks
        if len({(t.metric, t.damping) for t in tasks}) != 1:
            raise InvalidInput(
                "the default QP needs one metric and damping for every FingertipTask"
            )
        cone = self.friction_cone
        c_pos, c_vel, table = self.joint_limit.constants
        cos, sin = cone.face_angles
        tol, max_iter = self._solver_settings()
        return DefaultQPSettings(
            tip_weights=np.array([t.weight for t in tasks], dtype=float),
            joint_finger=self.joint_finger,
            joint_metric=tasks[0].metric == "joint",
            tip_damping=float(tasks[0].damping),
            damping_weight=float(self.damping_task.weight),
            posture_weight=float(self.posture_task.weight),
            c_pos=float(c_pos),
            c_vel=float(c_vel),
            limit_table=table,
            joint_slack_weight=float(self.joint_limit.slack_weight),
            tau_max=self.torque_limit.tau_max,
            face_cos=cos,
            face_sin=sin,
            slope=float(cone.slope),
            f_min=float(cone.f_min),
            f_max=float(cone.f_max),
            friction_slack_weight=float(cone.slack_weight),
            contact_damping=float(self.contact_damping),
            singular_threshold=SINGULAR_THRESHOLD,
            singular_damping=SINGULAR_DAMPING,
            tol=float(tol),
            max_iter=int(max_iter),
        )
