"""Shared QP test cases: random realistic TriFinger states and a synthetic 4 x 4 hand."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from handqp import HandModel
from handqp.control.command import CartesianCommand


def random_case(
    hand: HandModel,
    rng: np.random.Generator,
    *,
    grasp: bool,
    scale: float = 1.0,
    spread: float = 0.3,
    speed: float = 0.5,
) -> tuple:
    """A state near the default pose and a command pushing the tips toward a cube.

    ``scale`` multiplies the command: 0.01 keeps every constraint inactive, 1 makes
    torque limits, joint limits and friction rows active on many cases.
    """
    q = np.clip(
        hand.q_default + rng.uniform(-spread, spread, hand.nv), hand.q_min + 1e-3, hand.q_max - 1e-3
    )
    dq = rng.normal(0.0, speed, hand.nv)
    state = hand.state(q, dq)
    center = state.tip_positions.mean(axis=0) + rng.normal(0.0, 0.01, 3)
    normals = center - state.tip_positions
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    forces = scale * (0.18 * normals + rng.normal(0.0, 0.1, normals.shape))
    command = CartesianCommand(
        forces=forces,
        phase="test",
        grasp_held=grasp,
        contact_points=state.tip_positions.copy(),
        contact_normals=normals,
        cube_position=center,
    )
    return state, command


def tips_command(state: object, grasp: bool) -> CartesianCommand:
    """0.3 N along every axis at each tip, contacts at the tips with normals straight
    down (the command of the singular-configuration tests)."""
    return CartesianCommand(
        forces=np.full((3, 3), 0.3),
        grasp_held=grasp,
        contact_points=state.tip_positions,
        contact_normals=np.tile([0.0, 0.0, -1.0], (3, 1)),
        cube_position=state.tip_positions.mean(axis=0),
    )


def four_finger_hand() -> HandModel:
    """A synthetic hand: four fingers of 4 revolute joints (abduction + 3 flexion)."""
    model = pin.Model()
    link = 0.06  # [m]
    for f in range(4):
        angle = f * np.pi / 2
        rot = pin.utils.rotate("z", angle)
        placement = pin.SE3(rot, np.array([0.04 * np.cos(angle), 0.04 * np.sin(angle), 0.3]))
        parent = 0
        for j in range(4):
            joint = pin.JointModelRX() if j == 0 else pin.JointModelRY()
            jid = model.addJoint(parent, joint, placement, f"finger{f}_joint{j}")
            inertia = pin.Inertia.FromBox(0.3, 0.015, 0.015, link)
            inertia.lever = np.array([0.0, 0.0, -link / 2])
            model.appendBodyToJoint(jid, inertia, pin.SE3.Identity())
            placement = pin.SE3(np.eye(3), np.array([0.0, 0.0, -link]))
            parent = jid
        model.addFrame(
            pin.Frame(
                f"tip{f}",
                parent,
                pin.SE3(np.eye(3), np.array([0.0, 0.0, -link])),
                pin.FrameType.OP_FRAME,
            )
        )
    hand = HandModel(
        model,
        [f"tip{f}" for f in range(4)],
        q_min=np.tile([-0.5, -0.2, -0.2, -0.2], 4),
        q_max=np.tile([0.5, 1.6, 1.6, 1.6], 4),
        v_max=10.0,
        tau_max=2.0,
        name="four_finger",
    )
    hand.q_default = np.tile([0.0, 0.6, 0.6, 0.6], 4)
    return hand
