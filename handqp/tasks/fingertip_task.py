r"""FingertipTask: the seed's Cartesian command of one finger as a least-squares term."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from handqp.errors import InvalidInput
from handqp.linalg import damped_least_squares
from handqp.tasks.task import Task, check_weight

if TYPE_CHECKING:
    from handqp.hand_state import HandState
    from handqp.tasks.contact_map import ContactMap

__all__ = ["METRICS", "FingertipTask"]

METRICS = ("cartesian", "joint")
"""The two metrics of :class:`FingertipTask`."""


class FingertipTask(Task):
    r"""Track the Cartesian command F_i of one finger.

    Two metrics with the same minimiser, the seed's damped pseudo-inverse (summed over
    the fingers of a hand whose fingers share no joints):

    - ``"cartesian"`` (DESIGN.md 3.2): A = J_i, e = F_i, i.e. :math:`w \|J_i u - F_i\|^2`;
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
    benchmark (README, "Results").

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

    def compute_error(
        self, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> np.ndarray:
        """F_i, shape (3,) (cartesian; the seed's units: a scaled tip displacement), or
        the seed's torque u*_i on the finger's joints [N m] (joint)."""
        forces = np.asarray(command.forces, dtype=float)  # type: ignore[attr-defined]
        if self.metric == "cartesian":
            return forces[self.finger]
        jacobian = state.tip_jacobians[self.finger]
        return damped_least_squares(jacobian, forces[self.finger], self.damping)[self.joints]

    def compute_jacobian(
        self, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> np.ndarray:
        """The tip Jacobian J_i, shape (3, nv) [m/rad] (cartesian), or the selection of
        the finger's joints S_i, shape (n_i, nv) (joint)."""
        if self.metric == "cartesian":
            return state.tip_jacobians[self.finger]
        selection = np.zeros((self.joints.size, state.q.shape[0]))
        selection[np.arange(self.joints.size), self.joints] = 1.0
        return selection

    def __repr__(self) -> str:
        return f"FingertipTask(finger={self.finger}, weight={self.weight}, metric={self.metric!r})"
