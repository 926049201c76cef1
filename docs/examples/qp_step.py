"""One QP control step by library import: a hand state, a Cartesian command, a torque.

Run it with ``python docs/examples/qp_step.py``.
"""

from __future__ import annotations

import numpy as np

import handqp
from handqp.control.command import CartesianCommand
from handqp.control.qp_inner_map import QPInnerMap


def main(steps: int = 1) -> np.ndarray:
    """Compute ``steps`` QP torques at the default pose and return the last one [N m]."""
    hand = handqp.trifingerpro()  # Pinocchio model from the URDF, real limits
    qp = QPInnerMap(hand)  # default solver: "goldfarb-idnani" (compiled, in handqp)
    q = hand.q_default
    dq = np.zeros(hand.nv)
    tau = np.zeros(hand.nv)
    for _ in range(steps):
        state = hand.state(q, dq)  # tip positions, Jacobians, h, g, M: once per step
        # Push every fingertip towards the centroid of the tips, 0.2 of the seed's units.
        centre = state.tip_positions.mean(axis=0)
        command = CartesianCommand(forces=0.2 * (centre - state.tip_positions))
        result = qp.torque(state, command)
        tau = result.tau
    print("tau [N m]:", np.round(tau, 4))
    print("status:", result.status, "| clipped:", result.clipped, "| fallback:", result.fallback)
    return tau


if __name__ == "__main__":
    main()
