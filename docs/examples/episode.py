"""A simulated RRC 2021 episode with the QP controller (short by default).

``main(steps=120_000)`` runs the full two-minute episode.
"""

from __future__ import annotations

import numpy as np

import handqp
from handqp.control.controller import make_controller
from handqp.rrc import sample_trajectory
from handqp.sim import Simulator, run_episode


def main(steps: int = 3000, log: str | None = None) -> float:
    """Run ``steps`` control steps (1 kHz) of trajectory seed 0; return the reward."""
    hand = handqp.trifingerpro()
    controller = make_controller(hand, inner="qp", grasp="triangle", interpolation="linear")
    trajectory = sample_trajectory(np.random.default_rng(0))
    result = run_episode(Simulator(hand), controller, trajectory, steps=steps)
    print(f"cumulative reward {result.summary.cumulative_reward:.1f} over {steps} steps")
    print(f"drops {result.info['drops']}, clipped {100 * result.info['clipped_fraction']:.1f} %")
    print(f"final cube position {np.round(result.log.cube_position[-1], 3)} [m]")
    if log:
        result.log.save(log)  # then: handqp plot LOG, handqp render --from-log LOG
    return result.summary.cumulative_reward


if __name__ == "__main__":
    main()
