"""Pseudo-inverse vs QP on one state: equal when no constraint is active.

With every fingertip weight 1 and no active constraint, the QP minimiser
(J^T J + lambda I)^-1 J^T F is the seed's J^T (J J^T + lambda I)^-1 F. A large command
saturates the torque limits: then the closed form clips joint by joint while the QP
returns the best torque inside the limits.
"""

from __future__ import annotations

import numpy as np

import handqp
from handqp.control.command import CartesianCommand
from handqp.control.pseudo_inverse import PseudoInverseInnerMap
from handqp.control.qp_inner_map import QPInnerMap


def compare(scale: float, steps: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Torques (pinv, qp) for a command of size ``scale`` at a seeded random state."""
    hand = handqp.trifingerpro()
    rng = np.random.default_rng(0)
    q = hand.q_default + rng.uniform(-0.1, 0.1, hand.nv)
    state = hand.state(q, np.zeros(hand.nv))
    command = CartesianCommand(forces=scale * rng.normal(size=(hand.n_fingers, 3)))
    pinv = PseudoInverseInnerMap(hand)
    # the default: every step is solved by the backend (closed_form_first=False)
    qp = QPInnerMap(hand)
    for _ in range(steps):
        tau_pinv = pinv.torque(state, command).tau
        tau_qp = qp.torque(state, command).tau
    return tau_pinv, tau_qp


def main(steps: int = 1) -> float:
    """Print both torques for a small and a saturating command; return the small gap."""
    small_pinv, small_qp = compare(0.01, steps)
    gap = float(np.max(np.abs(small_pinv - small_qp)) / np.max(np.abs(small_pinv)))
    print(f"small command: max relative difference {gap:.1e}")
    big_pinv, big_qp = compare(2.0, steps)
    print("large command, pinv (clipped):", np.round(big_pinv, 3))
    print("large command, qp (in limits):", np.round(big_qp, 3))
    return gap


if __name__ == "__main__":
    main()
