"""Torque action: the agent commands the 9 joint torques directly [N m].

Values outside the torque limit are clipped to it, as the platform does (the
simulator clips again, to the same limit); the torque is held over the ``step_size``
control steps of an action.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from handqp.envs.action_check import clipped_action
from handqp.hand_model import HandModel
from handqp.observation import Observation
from handqp.rrc.trajectory import Trajectory

__all__ = ["HeldTorque", "TorqueAction"]


class HeldTorque:
    """A controller that returns the same torque at every step until told another.

    Attributes:
        torque: the torque it returns, shape (nv,) [N m] (zero after :meth:`reset`).
    """

    def __init__(self, nv: int) -> None:
        self.torque = np.zeros(nv)

    def reset(self, trajectory: Trajectory) -> None:
        """Start an episode with zero torque."""
        self.torque = np.zeros_like(self.torque)

    def step(self, observation: Observation) -> np.ndarray:
        """The held torque [N m]."""
        return self.torque


class TorqueAction:
    """The ``"torque"`` action space: joint torques within ±tau_max [N m].

    Args:
        hand: the hand (its torque limit bounds the space).

    Attributes:
        low, high: the clip of an action, -tau_max and tau_max, float64 (nv,) [N m]
            (the space's float32 bounds are these, rounded).
    """

    name = "torque"

    def __init__(self, hand: HandModel) -> None:
        self.hand = hand
        limit = np.asarray(hand.tau_max, dtype=float)
        self.low, self.high = -limit, limit.copy()
        bound = limit.astype(np.float32)
        self.space = gym.spaces.Box(-bound, bound, dtype=np.float32)
        self.controller = HeldTorque(hand.nv)

    def new_controller(self) -> HeldTorque:
        """A fresh controller for a new episode (also kept as :attr:`controller`)."""
        self.controller = HeldTorque(self.hand.nv)
        return self.controller

    def set(self, action: object) -> None:
        """Hold ``action`` [N m], clipped to the torque limit, for the next steps.

        Raises:
            InvalidInput: not 9 finite numbers.
        """
        self.controller.torque = clipped_action(action, self.low, self.high, self.name)
