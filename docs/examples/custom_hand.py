"""A custom hand built in code: four planar-ish fingers of three joints each.

Any fixed-base Pinocchio model with one-DoF joints and one frame per fingertip is a
:class:`handqp.HandModel`. This one is synthetic (no URDF, so no MuJoCo scene), but the
controllers only need its kinematics, dynamics and limits.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

import handqp
from handqp.control.command import CartesianCommand
from handqp.control.pseudo_inverse import PseudoInverseInnerMap
from handqp.control.qp_inner_map import QPInnerMap


def four_finger_model(link_length: float = 0.08, link_mass: float = 0.05) -> pin.Model:
    """Four fingers around a palm at z = 0.25 m, each a yaw joint and two pitch joints."""
    model = pin.Model()
    inertia = pin.Inertia.FromCylinder(link_mass, 0.01, link_length)
    for k in range(4):
        angle = k * np.pi / 2
        base = pin.SE3(
            pin.utils.rotate("z", angle),
            np.array([0.06 * np.cos(angle), 0.06 * np.sin(angle), 0.25]),
        )
        parent = 0
        placement = base
        for j, axis in enumerate(("Z", "Y", "Y")):
            joint = pin.JointModelRZ() if axis == "Z" else pin.JointModelRY()
            parent = model.addJoint(parent, joint, placement, f"finger{k}_joint{j}")
            com = pin.SE3(np.eye(3), np.array([0.0, 0.0, -link_length / 2]))
            model.appendBodyToJoint(
                parent, inertia.se3Action(com) if j else inertia, pin.SE3.Identity()
            )
            placement = pin.SE3(np.eye(3), np.array([0.0, 0.0, -link_length]) if j else np.zeros(3))
        tip = pin.Frame(f"tip{k}", parent, 0, placement, pin.FrameType.OP_FRAME)
        model.addFrame(tip)
    return model


def main(steps: int = 10) -> np.ndarray:
    """Drive the four tips towards their centroid for ``steps`` QP steps (kinematic)."""
    model = four_finger_model()
    hand = handqp.HandModel(
        model,
        [f"tip{k}" for k in range(4)],
        q_min=np.tile([-0.8, -1.5, -2.0], 4),
        q_max=np.tile([0.8, 1.5, 2.0], 4),
        v_max=5.0,
        tau_max=0.5,
        name="four-finger",
    )
    hand.q_default = np.tile([0.0, 0.3, 0.6], 4)
    qp = QPInnerMap(hand)
    pinv = PseudoInverseInnerMap(hand)
    q, dq = hand.q_default.copy(), np.zeros(hand.nv)
    for _ in range(steps):
        state = hand.state(q, dq)
        centre = state.tip_positions.mean(axis=0)
        command = CartesianCommand(forces=0.05 * (centre - state.tip_positions))
        tau = qp.torque(state, command).tau
        gap = np.max(np.abs(tau - pinv.torque(state, command).tau))
        # a crude integrator, only to move the state: ddq = M^-1 (tau - h)
        ddq = np.linalg.solve(state.M, tau - state.h)
        dq = dq + 1e-3 * ddq
        q = np.clip(q + 1e-3 * dq, hand.q_min, hand.q_max)
    print(hand, f"nv={hand.nv}")
    print("last torque [N m]:", np.round(tau, 4))
    # The links are light, so the joint-limit rows (bounds on ddq = M^-1 u over 5 ms)
    # become active and the QP departs from the pseudo-inverse: qp_solves counts it.
    print(f"|QP - pinv| at the last step: {gap:.1e} N m; QP stats: {qp.stats}")
    return tau


if __name__ == "__main__":
    main()
