r"""The whole-hand QP's variables and the per-step data its tasks and constraints read.

While a grasp is held the hand and the cube are one system. The decision vector is

.. math::

    x = [\ddot q;\; f_1 \dots f_m;\; a;\; \alpha;\; f_t;\; s_c;\; s_q]

- :math:`\ddot q` (nv) joint accelerations [rad/s^2];
- :math:`f_i` (3 each) the force fingertip i exerts **on the cube**, world frame [N]
  (the cube pushes the tip back with :math:`-f_i`);
- :math:`a` (3) the cube centre's linear acceleration, world frame [m/s^2];
- :math:`\alpha` (3) the cube's angular acceleration, world frame [rad/s^2];
- :math:`f_t` (0 or 1) the table's vertical support force on the cube [N], a variable
  only while the cube is at the floor (:attr:`WholeHandVariables.table`);
- :math:`s_c` (m) one slack per finger of the contact-force rows [N];
- :math:`s_q` (nv) one slack per joint of the joint-acceleration rows [N m].

:class:`WholeHandVariables` is the one place that orders and names these blocks;
:class:`WholeHandStep` carries everything else a step's tasks and constraints read
(cube state, contacts, references), so each of them is a function of
(:class:`~handqp.hand_state.HandState`, :class:`WholeHandStep`).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass

import numpy as np

from handqp.compiled import kernel

__all__ = [
    "ACCELERATION",
    "ANGULAR",
    "CONTACT_SLACK",
    "FORCES",
    "JOINT_SLACK",
    "SIZE",
    "PlanBlocks",
    "TABLE",
    "WholeHandStep",
    "WholeHandVariables",
    "wholehand_offsets",
]

FORCES, ACCELERATION, ANGULAR, TABLE, CONTACT_SLACK, JOINT_SLACK, SIZE = range(7)
"""Indices into :attr:`WholeHandVariables.offsets`: where f, a, alpha, f_t, s_c and s_q
start, and n."""


@kernel
def wholehand_offsets(nv: int, n_fingers: int, table: bool) -> tuple:
    """Where each block of x starts (ddq starts at 0): (forces, acceleration,
    angular_acceleration, table_force, contact_slack, joint_slack, n), n the length."""
    forces = nv
    acceleration = forces + 3 * n_fingers
    angular = acceleration + 3
    table_force = angular + 3
    contact_slack = table_force + (1 if table else 0)
    joint_slack = contact_slack + n_fingers
    size = joint_slack + nv
    return (forces, acceleration, angular, table_force, contact_slack, joint_slack, size)


class WholeHandVariables:
    """The blocks of the whole-hand decision vector x, in order (see the module).

    Args:
        nv: number of joints.
        n_fingers: number of fingers in contact m.
        table: whether the table support force f_t is a variable.

    Attributes:
        ddq: the slice of x holding the joint accelerations (nv) [rad/s^2].
        forces: the slice of the contact forces f (3 m) [N].
        acceleration: the slice of the cube's linear acceleration (3) [m/s^2].
        angular_acceleration: the slice of its angular acceleration (3) [rad/s^2].
        table_force: the slice of the table support force (1 or 0) [N].
        contact_slack: the slice of the friction rows' slacks (m) [N].
        joint_slack: the slice of the joint-limit rows' slacks (nv).
        n: number of variables.
        offsets: :func:`wholehand_offsets` as an int64 array (what compiled code takes).
    """

    def __init__(self, nv: int, n_fingers: int, table: bool) -> None:
        self.nv = int(nv)
        self.n_fingers = int(n_fingers)
        self.table = bool(table)
        starts = (0, *wholehand_offsets(self.nv, self.n_fingers, self.table))
        self.offsets = np.array(starts[1:], dtype=np.int64)
        names = (
            "ddq",
            "forces",
            "acceleration",
            "angular_acceleration",
            "table_force",
            "contact_slack",
            "joint_slack",
        )
        self.blocks: dict[str, slice] = {
            name: slice(starts[k], starts[k + 1]) for k, name in enumerate(names)
        }
        self.n = starts[-1]
        self.ddq = self.blocks["ddq"]
        self.forces = self.blocks["forces"]
        self.acceleration = self.blocks["acceleration"]
        self.angular_acceleration = self.blocks["angular_acceleration"]
        self.table_force = self.blocks["table_force"]
        self.contact_slack = self.blocks["contact_slack"]
        self.joint_slack = self.blocks["joint_slack"]

    def force(self, i: int) -> slice:
        """The slice of f_i, finger i's force on the cube [N]."""
        start = self.forces.start + 3 * i
        return slice(start, start + 3)

    def block(self, x: np.ndarray, name: str) -> np.ndarray:
        """x's block ``name`` (a view): one of :attr:`blocks`, ``forces`` as shape (m,
        3), or "terms_slack", the entries of x after its n (the slack variables of a
        user's constraints; only when x has any).

        Raises:
            KeyError: no such block.
        """
        if name == "forces":
            return x[self.forces].reshape(self.n_fingers, 3)
        if name == "terms_slack" and x.shape[0] > self.n:
            return x[self.n :]
        return x[self.blocks[name]]

    def split(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """x split into its named blocks (views, :meth:`block`); ``forces`` as shape (m, 3)."""
        return {name: self.block(x, name) for name in self.blocks}

    def __repr__(self) -> str:
        return f"WholeHandVariables(nv={self.nv}, n_fingers={self.n_fingers}, table={self.table})"


class PlanBlocks(Mapping):
    """The named blocks of a plan x, read-only, each a view made when first read
    (:meth:`WholeHandVariables.block`): the names of
    :attr:`WholeHandVariables.blocks`, then "terms_slack" when x has entries after
    its n.

    Args:
        variables: the layout of x.
        x: the plan, (n,) or (n + s,) with s slack variables of a user's constraints.
    """

    __slots__ = ("_parts", "variables", "x")

    def __init__(self, variables: WholeHandVariables, x: np.ndarray) -> None:
        self.variables = variables
        self.x = x
        self._parts: dict[str, np.ndarray] = {}

    def __getitem__(self, name: str) -> np.ndarray:
        part = self._parts.get(name)
        if part is None:
            part = self._parts[name] = self.variables.block(self.x, name)
        return part

    def __iter__(self) -> Iterator[str]:
        yield from self.variables.blocks
        if self.x.shape[0] > self.variables.n:
            yield "terms_slack"

    def __len__(self) -> int:
        return len(self.variables.blocks) + (self.x.shape[0] > self.variables.n)

    def __repr__(self) -> str:
        return f"PlanBlocks({dict(self)!r})"


@dataclass(frozen=True)
class WholeHandStep:
    """What the whole-hand tasks and constraints read beside the hand state.

    All vectors in the world frame.

    Attributes:
        variables: the layout of x.
        cube_position: cube centre c, shape (3,) [m].
        cube_velocity: cube centre velocity v_c, shape (3,) [m/s].
        cube_angular_velocity: cube angular velocity omega, shape (3,) [rad/s].
        cube_mass: the cube mass m_o [kg].
        cube_inertia: the cube's inertia about its centre, world frame, (3, 3) [kg m^2].
        tip_bias: each tip's acceleration at zero joint acceleration, dJ_i dq, shape
            (m, 3) [m/s^2].
        contact_points: where each finger's force acts on the cube surface, shape
            (m, 3) [m].
        contact_normals: inward unit normals of the contacted faces (tip into cube),
            shape (m, 3).
        grasp_matrix: the grasp matrix G at ``contact_points`` about the cube centre,
            shape (6, 3 m) (:func:`~handqp.tasks.grasp_matrix`).
        tip_targets: the grasp-time tip centres carried with the cube pose, p_i*,
            shape (m, 3) [m].
        acceleration_ref: desired cube acceleration a_ref, shape (3,) [m/s^2].
        angular_acceleration_ref: desired angular acceleration alpha_ref, shape (3,)
            [rad/s^2].
        squeeze: target normal force of each finger, shape (m,) [N].
        grasp_stiffness: k_g of the grasp-holding term [1/s^2].
        grasp_damping: d_g of the grasp-holding term [1/s].
        joint_damping: viscous friction of each joint the torque must overcome,
            shape (nv,) [N m s/rad] (None: none).
        friction: the tip-cube friction coefficient the cone rows take (None: the
            constraint's own).
    """

    variables: WholeHandVariables
    cube_position: np.ndarray
    cube_velocity: np.ndarray
    cube_angular_velocity: np.ndarray
    cube_mass: float
    cube_inertia: np.ndarray
    tip_bias: np.ndarray
    contact_points: np.ndarray
    contact_normals: np.ndarray
    grasp_matrix: np.ndarray
    tip_targets: np.ndarray
    acceleration_ref: np.ndarray
    angular_acceleration_ref: np.ndarray
    squeeze: np.ndarray
    grasp_stiffness: float = 0.0
    grasp_damping: float = 0.0
    joint_damping: np.ndarray | None = None
    friction: float | None = None
