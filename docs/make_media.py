"""Regenerate docs/assets/qp_carry.gif: the QP controller carrying the cube.

Usage (from the repository root; about half a minute)::

    MUJOCO_GL=egl python docs/make_media.py

Three goals, 5 s each, played back at twice real time, 240 x 176 pixels, 8 frames per
second of video: a GIF of 60 frames, small enough to commit.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

import handqp
from handqp.control.controller import make_controller
from handqp.rrc import Trajectory
from handqp.sim import Simulator, run_episode
from handqp.sim.render import CameraView, render_log

OUT = Path(__file__).parent / "assets" / "qp_carry.gif"
TRAJECTORY = Trajectory(
    start_steps=np.array([0, 5000, 10000]),
    goals=np.array([[0.0, 0.06, 0.08], [0.04, -0.05, 0.06], [-0.05, 0.0, 0.07]]),
)


def main(steps: int = 15_000, out: Path = OUT) -> int:
    """Run the QP controller along :data:`TRAJECTORY` and write the GIF; return frames."""
    hand = handqp.trifingerpro()
    sim = Simulator(hand)
    controller = make_controller(hand, inner="qp", grasp="triangle")
    result = run_episode(sim, controller, TRAJECTORY, steps=steps)
    print(f"cumulative reward {result.summary.cumulative_reward:.1f}, drops {result.info['drops']}")
    frames = render_log(
        sim,
        result.log,
        out,
        fps=8,
        speed=2.0,
        width=240,
        height=176,
        camera=CameraView(distance=0.6, lookat=(0.0, 0.0, 0.05)),
    )
    print(f"{frames} frames -> {out} ({out.stat().st_size / 1e3:.0f} kB)")
    return frames


if __name__ == "__main__":
    main()
