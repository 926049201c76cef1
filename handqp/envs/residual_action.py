"""Residual action: the ``wholehand-triangle`` benchmark controller runs, and the agent
adds a bounded offset to its carry's cube-acceleration reference and squeeze.

The action is 4 numbers in [-1, 1]: the first three scale
:data:`ACCELERATION_OFFSET_MAX` into an offset on the cube-acceleration reference
a_ref (world x, y, z) [m/s^2], the fourth scales :data:`SQUEEZE_OFFSET_MAX` into an
offset on every finger's squeeze target [N] (the sum is kept >= 0). Values outside
[-1, 1] are clipped to it. The offsets act on held steps only
(:class:`~handqp.envs.residual_inner_map.ResidualInnerMap`); while the controller
approaches or regrasps, the action has no effect. A zero action is exactly the
``wholehand-triangle`` controller.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from handqp.bench.configs import CONFIGS
from handqp.control.controller import HandController, make_controller
from handqp.envs.action_check import clipped_action
from handqp.envs.residual_inner_map import ResidualInnerMap
from handqp.hand_model import HandModel

__all__ = ["ACCELERATION_OFFSET_MAX", "RESIDUAL_CONFIG", "SQUEEZE_OFFSET_MAX", "ResidualAction"]

RESIDUAL_CONFIG = "wholehand-triangle"
"""The benchmark configuration the residual acts on."""

ACCELERATION_OFFSET_MAX = 2.0
"""Largest offset on each axis of the cube-acceleration reference [m/s^2] (the carry's
own cap ``ObjectGains.max_acceleration``)."""

SQUEEZE_OFFSET_MAX = 1.0
"""Largest offset on the squeeze target [N] (the carry's own squeeze)."""


_LOW, _HIGH = np.full(4, -1.0), np.full(4, 1.0)
"""The bounds of the residual action."""


class ResidualAction:
    """The ``"residual"`` action space: shape (4,), each value in [-1, 1].

    Args:
        hand: the hand.
    """

    name = "residual"

    def __init__(self, hand: HandModel) -> None:
        self.hand = hand
        self.space = gym.spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)
        self.controller = self.new_controller()

    def new_controller(self) -> HandController:
        """A fresh ``wholehand-triangle`` controller whose inner map takes the offsets
        (also kept as :attr:`controller`)."""
        config = CONFIGS[RESIDUAL_CONFIG]
        controller = make_controller(self.hand, **config.controller_kwargs())  # type: ignore[arg-type]
        controller.inner = ResidualInnerMap(controller.inner)  # type: ignore[assignment]
        self.controller = controller
        return controller

    @property
    def residual(self) -> ResidualInnerMap:
        """The controller's offsetting inner map."""
        return self.controller.inner  # type: ignore[return-value]

    def set(self, action: object) -> None:
        """Offset the carry by ``action`` (clipped to [-1, 1]) for the next steps.

        Raises:
            InvalidInput: not 4 finite numbers.
        """
        values = clipped_action(action, _LOW, _HIGH, self.name)
        residual = self.residual
        residual.acceleration_offset = ACCELERATION_OFFSET_MAX * values[:3]
        residual.squeeze_offset = SQUEEZE_OFFSET_MAX * float(values[3])
