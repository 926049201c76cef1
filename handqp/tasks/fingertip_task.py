r"""FingertipTask: the seed's Cartesian command of one finger as a least-squares term."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from handqp.compiled import kernel
from handqp.errors import InvalidInput
from handqp.linalg import spd_solve3, tip_gram
from handqp.tasks.task import Objective, Task, check_weight

if TYPE_CHECKING:
    from handqp.hand_state import HandState
    from handqp.tasks.contact_map import ContactMap

__all__ = ["METRICS", "FingertipTask", "add_fingertip_objective"]

METRICS = ("cartesian", "joint")
"""The two metrics of :class:`FingertipTask`."""


@kernel
def add_fingertip_objective(
    J: np.ndarray,
    forces: np.ndarray,
    finger: int,
    weight: float,
    joint_metric: bool,
    damping: float,
    joint_finger: np.ndarray,
    P: np.ndarray,
    q: np.ndarray,
) -> bool:
    r"""Add finger ``finger``'s term :math:`w \|A u - e\|^2` to the objective
    :math:`\tfrac12 u^T P u + q^T u` (P[:nv, :nv] += 2 w A^T A, q[:nv] -= 2 w A^T e).

    Args:
        J: stacked tip Jacobians (3 m, nv) [m/rad]; forces: commands F (m, 3).
        finger: i; weight: w; joint_metric: the metric (see :class:`FingertipTask`).
        damping: lambda of the joint metric's pseudo-inverse.
        joint_finger: (nv,) ints, ``finger`` on the joints of this finger (the joint
            metric's selection S_i).
        P, q: the objective, added to.

    Returns:
        False when J_i J_i^T + lambda I is not numerically positive definite (the joint
        metric; nothing added), else True.
    """
    nv = J.shape[1]
    row = 3 * finger
    w2 = 2.0 * weight
    f0, f1, f2 = forces[finger, 0], forces[finger, 1], forces[finger, 2]
    if joint_metric:
        a00, a01, a02, a11, a12, a22 = tip_gram(J, row, damping)
        ok, x0, x1, x2 = spd_solve3(a00, a01, a02, a11, a12, a22, f0, f1, f2)
        if not ok:
            return False
        for j in range(nv):
            if joint_finger[j] == finger:
                P[j, j] += w2
                q[j] -= w2 * (J[row, j] * x0 + J[row + 1, j] * x1 + J[row + 2, j] * x2)
        return True
    for a in range(nv):
        ja0, ja1, ja2 = J[row, a], J[row + 1, a], J[row + 2, a]
        if ja0 == 0.0 and ja1 == 0.0 and ja2 == 0.0:
            continue  # a joint that does not move this tip
        q[a] -= w2 * (ja0 * f0 + ja1 * f1 + ja2 * f2)
        for b in range(nv):
            P[a, b] += w2 * (ja0 * J[row, b] + ja1 * J[row + 1, b] + ja2 * J[row + 2, b])
    return True


class FingertipTask(Task):
    r"""Track the Cartesian command F_i of one finger.

    Two metrics with the same minimiser, the seed's damped pseudo-inverse (summed over
    the fingers of a hand whose fingers share no joints):

    - ``"cartesian"``: A = J_i, e = F_i, i.e. :math:`w \|J_i u - F_i\|^2`;
      with a :class:`DampingTask` of weight lambda the minimiser is
      :math:`J^T (J J^T + \lambda I)^{-1} F`.
    - ``"joint"``: A = S_i (the finger's joints), e = :math:`u^*_i = J_i^T (J_i J_i^T +
      \lambda I)^{-1} F_i` restricted to them, i.e. :math:`w \|S_i u - u^*_i\|^2`, the
      distance in joint torque to the seed's torque of that finger. For a square J_i it
      is the Cartesian error in the metric :math:`(J_i J_i^T)^{-1}`.

    They differ once a constraint is active. With only the torque limits active, the
    joint metric's optimum is the seed's per-joint clip (the Euclidean projection onto
    a box is the clip), so that QP is the seed's controller plus whatever the other
    constraints add; the Cartesian metric instead re-distributes torque over the
    unsaturated joints to keep J_i u close to F_i. Which pays is measured in the
    benchmark (docs: Benchmark results).

    Args:
        finger: index of the finger (row of ``command.forces``).
        weight: task weight w.
        metric: "cartesian" or "joint".
        joints: the finger's joint indices (``HandModel.finger_joints[finger]``);
            required by the joint metric.
        damping: lambda of the joint metric's pseudo-inverse (the seed's 1e-6).
    """

    def __init__(
        self,
        finger: int,
        weight: float = 1.0,
        metric: str = "cartesian",
        joints: Sequence[int] | np.ndarray | None = None,
        damping: float = 1e-6,
    ) -> None:
        super().__init__(weight)
        if int(finger) != finger or finger < 0:
            raise InvalidInput(f"finger must be a non-negative integer, got {finger!r}")
        if metric not in METRICS:
            raise InvalidInput(f"metric must be one of {', '.join(METRICS)}, got {metric!r}")
        if metric == "joint" and joints is None:
            raise InvalidInput("the joint metric needs the finger's joints (joints=...)")
        self.finger = int(finger)
        self.metric = metric
        self.joints = None if joints is None else np.asarray(joints, dtype=int)
        self.damping = check_weight(damping, "damping")
        self._joint_finger: np.ndarray | None = None

    def compute_error(
        self, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> np.ndarray:
        """F_i, shape (3,) (cartesian; the seed's units: a scaled tip displacement), or
        the seed's torque u*_i on the finger's joints [N m] (joint)."""
        forces = np.asarray(command.forces, dtype=float)  # type: ignore[attr-defined,type-var]
        if self.metric == "cartesian":
            return forces[self.finger]
        _, c = self._terms(state, command, 1.0)
        return -0.5 * c[self.joints]

    def compute_jacobian(
        self, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> np.ndarray:
        """The tip Jacobian J_i, shape (3, nv) [m/rad] (cartesian), or the selection of
        the finger's joints S_i, shape (n_i, nv) (joint)."""
        if self.metric == "cartesian":
            return state.tip_jacobians[self.finger]
        joints = self.joints
        if joints is None:
            raise InvalidInput("FingertipTask(metric='joint') needs the finger's joints")
        selection = np.zeros((joints.size, state.q.shape[0]))
        selection[np.arange(joints.size), joints] = 1.0
        return selection

    def active_objective(
        self, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> Objective:
        """The task as ``Objective(H = 2 w A^T A, c = -2 w A^T e)``, by
        :func:`add_fingertip_objective` (the kernel the fused QP step composes).

        Raises:
            InvalidInput: the forces are not (m, 3) with this finger among them, or
                J_i J_i^T + lambda I is not numerically positive definite.
        """
        return Objective(*self._terms(state, command, self.weight))

    def _terms(self, state: HandState, command: object, weight: float) -> tuple:
        """(H, c) of the task with weight ``weight``."""
        nv = state.q.shape[0]
        forces = np.ascontiguousarray(command.forces, dtype=float)  # type: ignore[attr-defined,type-var]
        if forces.ndim != 2 or forces.shape[1] != 3 or forces.shape[0] <= self.finger:
            raise InvalidInput(f"command.forces must have shape (m, 3), got {forces.shape}")
        joint_finger = self._joint_finger
        if joint_finger is None or joint_finger.shape[0] != nv:
            joint_finger = np.full(nv, -1, dtype=np.int64)
            if self.joints is not None:
                joint_finger[self.joints] = self.finger
            self._joint_finger = joint_finger
        H = np.zeros((nv, nv))
        c = np.zeros(nv)
        if not add_fingertip_objective(
            np.ascontiguousarray(state.jacobian),
            forces,
            self.finger,
            weight,
            self.metric == "joint",
            self.damping,
            joint_finger,
            H,
            c,
        ):
            raise InvalidInput(f"finger {self.finger}: J J^T + damping I is not positive definite")
        return H, c

    def __repr__(self) -> str:
        return f"FingertipTask(finger={self.finger}, weight={self.weight}, metric={self.metric!r})"
