"""The controller interface the episode runner drives.

A controller is any object with ``reset(trajectory)`` and ``step(observation) ->
torque``; it never imports the simulator, so the same object drives MuJoCo, another
simulator or the real robot.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from handqp.observation import Observation
from handqp.rrc.trajectory import Trajectory

__all__ = ["Controller"]


@runtime_checkable
class Controller(Protocol):
    """Anything that maps observations to joint torques."""

    def reset(self, trajectory: Trajectory) -> None:
        """Start a new episode that follows ``trajectory``."""

    def step(self, observation: Observation) -> np.ndarray:
        """Return the joint torque command for this step, shape (nv,) [N m]."""
