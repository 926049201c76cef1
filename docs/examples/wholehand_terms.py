"""A user's task and constraint in the whole-hand QP: keep the cube level, press gently.

The whole-hand QP's variables are x = [ddq; f; a; alpha; f_t; s_c; s_q]; a task returns
an error e and a matrix A over x, a constraint rows G x <= h, both reading the step's
``WholeHandStep`` (``step.variables`` names the blocks of x). Here the task
w ||alpha||^2 asks for no angular acceleration of the cube (against the built-in
w_r ||alpha - alpha_ref||^2), and the constraint caps finger 0's planned normal force,
n_0 . f_0 <= 1.5 N, below the 2 N squeeze.
"""

from __future__ import annotations

import numpy as np

import handqp
from handqp.constraints import Constraint, LinearConstraint
from handqp.control.controller import make_controller
from handqp.control.object_command import ObjectCommand
from handqp.hand_state import HandState
from handqp.rrc.world import JOINT_DAMPING
from handqp.tasks import Task
from handqp.wholehand_variables import WholeHandStep


class LevelCubeTask(Task):
    """Keep the cube from turning: w ||alpha||^2, alpha the cube's angular acceleration
    [rad/s^2]; w in (rad/s^2)^-2."""

    def n_variables(self, state: HandState, step: WholeHandStep) -> int:
        """The task acts on the whole x."""
        return step.variables.n

    def compute_error(self, state: HandState, step: WholeHandStep, contacts=None) -> np.ndarray:
        """Target e = 0 [rad/s^2]."""
        return np.zeros(3)

    def compute_jacobian(self, state: HandState, step: WholeHandStep, contacts=None) -> np.ndarray:
        """The rows that select alpha in x, shape (3, n)."""
        A = np.zeros((3, step.variables.n))
        A[:, step.variables.angular_acceleration] = np.eye(3)
        return A


class NormalForceLimit(Constraint):
    """Finger ``finger``'s planned normal force at most ``f_max`` [N] (hard): n_i . f_i
    <= f_max, n_i the inward unit normal of its face."""

    def __init__(self, finger: int, f_max: float) -> None:
        super().__init__(soft=False)
        self.finger, self.f_max = finger, float(f_max)

    def compute(self, state: HandState, step: WholeHandStep, contacts=None) -> LinearConstraint:
        """One row over x, on f_i."""
        G = np.zeros((1, step.variables.n))
        G[0, step.variables.force(self.finger)] = step.contact_normals[self.finger]
        return LinearConstraint(G, np.array([self.f_max]))


def build(**terms: object) -> handqp.HandController:
    """The benchmark's whole-hand controller (docs/examples/wholehand.py) with ``terms``
    (``tasks=[...]``, ``constraints=[...]``) added to its QP."""
    hand = handqp.trifingerpro()
    return make_controller(
        hand,
        inner="wholehand",
        grasp="triangle",
        interpolation="none",
        joint_damping=JOINT_DAMPING,
        **terms,
    )


def held_step(hand: handqp.HandModel) -> tuple[HandState, ObjectCommand]:
    """A cube held at rest between the tips at the default pose, asked to spin up about
    the vertical (alpha_ref = 2 rad/s^2) with a 2 N squeeze."""
    state = hand.state(hand.q_default)
    tips = state.tip_positions
    centre = tips.mean(axis=0)
    normals = (centre - tips) / np.linalg.norm(centre - tips, axis=1, keepdims=True)
    command = ObjectCommand(
        forces=np.zeros((hand.n_fingers, 3)),
        grasp_held=True,
        contact_normals=normals,
        cube_position=centre,
        cube_rotation=np.eye(3),
        cube_velocity=np.zeros(3),
        cube_angular_velocity=np.zeros(3),
        acceleration=np.zeros(3),
        angular_acceleration=np.array([0.0, 0.0, 2.0]),
        squeeze=2.0,
        tip_targets=tips.copy(),
    )
    return state, command


def main(steps: int = 1) -> dict[str, dict[str, np.ndarray]]:
    """The planned alpha [rad/s^2] and normal forces [N] of one held step, without and
    with the task (w = 10) and the constraint (1.5 N on finger 0)."""
    plain = build().inner
    terms = build(tasks=[LevelCubeTask(10.0)], constraints=[NormalForceLimit(0, 1.5)]).inner
    state, command = held_step(plain.hand)
    out = {}
    for name, inner in (("plain", plain), ("terms", terms)):
        for _ in range(steps):
            inner.torque(state, command)
        plan = inner.last_plan
        normal = np.einsum("ij,ij->i", plan["forces"], command.contact_normals)
        out[name] = {"angular_acceleration": plan["angular_acceleration"], "normal": normal}
        print(
            f"{name:6s} alpha {np.round(plan['angular_acceleration'], 3)} rad/s^2, "
            f"normal forces {np.round(normal, 3)} N"
        )
    return out


if __name__ == "__main__":
    main()
