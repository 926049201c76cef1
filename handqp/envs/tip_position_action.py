"""Tip-position action: the agent sets a target for each fingertip [m], which the
fingertip QP (:class:`~handqp.control.qp_inner_map.QPInnerMap`) tracks.

Each control step, the fingertip law :class:`~handqp.control.tip_pd.TipPD` (the seed's
approach gains, k_p = 0.5) turns the targets into the Cartesian command F and the QP
maps F to a torque inside the torque and joint limits. Targets outside the box
:data:`TIP_TARGET_LOW` .. :data:`TIP_TARGET_HIGH` are clipped to it.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from handqp.control.command import CartesianCommand
from handqp.control.qp_inner_map import QPInnerMap
from handqp.control.tip_pd import TipGains, TipPD
from handqp.envs.action_check import clipped_action
from handqp.errors import HandQPError
from handqp.hand_model import HandModel
from handqp.observation import Observation
from handqp.rrc.trajectory import Trajectory

__all__ = ["TIP_TARGET_HIGH", "TIP_TARGET_LOW", "TipPositionAction", "TipTargetController"]

TIP_TARGET_LOW = np.array([-0.3, -0.3, 0.0])
"""Lowest fingertip target, per axis, world frame [m]."""

TIP_TARGET_HIGH = np.array([0.3, 0.3, 0.3])
"""Highest fingertip target, per axis, world frame [m]."""

TIP_GAINS = TipGains(k_p=0.5)
"""Gains of the fingertip law (the seed's GoToInit gains in simulation)."""


class TipTargetController:
    """Drives every fingertip toward its target through the fingertip QP.

    Args:
        hand: the hand.
        solver: the QP backend.

    Attributes:
        targets: the fingertip targets, shape (m, 3) [m] (after :meth:`reset`: the
            tips of the default pose, so a first step without an action holds them).
    """

    def __init__(self, hand: HandModel, solver: str = "goldfarb-idnani") -> None:
        self.hand = hand
        self.inner = QPInnerMap(hand, solver)
        self.law = TipPD(TIP_GAINS)
        self.targets = hand.tip_positions(hand.q_default)

    def reset(self, trajectory: Trajectory) -> None:
        """Start an episode: targets at the default pose's tips."""
        self.law.reset()
        self.targets = self.hand.tip_positions(self.hand.q_default)

    def step(self, observation: Observation) -> np.ndarray:
        """The torque toward the targets [N m]; zero torque if the joint state is not
        usable (as :class:`~handqp.control.controller.HandController` does)."""
        try:
            state = self.hand.state(observation.q, observation.dq)
        except HandQPError:
            return np.zeros(self.hand.nv)
        forces = self.law.law(state.tip_positions, self.targets, None)
        command = CartesianCommand(
            forces=forces,
            tip_forces=observation.tip_forces,
            contact_torque=observation.contact_torque,
        )
        return self.inner.torque(state, command).tau


class TipPositionAction:
    """The ``"tip-position"`` action space: 3 fingertip targets, (x, y, z) each,
    flattened to shape (9,) [m].

    Args:
        hand: the hand.
    """

    name = "tip-position"

    def __init__(self, hand: HandModel) -> None:
        self.hand = hand
        m = hand.n_fingers
        self.low = np.tile(TIP_TARGET_LOW, m)
        self.high = np.tile(TIP_TARGET_HIGH, m)
        self.space = gym.spaces.Box(
            self.low.astype(np.float32), self.high.astype(np.float32), dtype=np.float32
        )
        self.controller = TipTargetController(hand)

    def new_controller(self) -> TipTargetController:
        """A fresh controller for a new episode (also kept as :attr:`controller`)."""
        self.controller = TipTargetController(self.hand)
        return self.controller

    def set(self, action: object) -> None:
        """Aim the fingertips at ``action`` [m], clipped to the target box.

        Raises:
            InvalidInput: not 3 m finite numbers.
        """
        targets = clipped_action(action, self.low, self.high, self.name)
        self.controller.targets = targets.reshape(-1, 3)
