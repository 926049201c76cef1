"""Action space: the names of the environment's action spaces and their common shape.

Each action space has a ``name``, a Gymnasium ``space``, a ``controller`` the episode
loop drives every control step, ``new_controller()`` (a fresh one per episode) and
``set(action)``, which checks the agent's action (:class:`~handqp.errors.InvalidInput`
for a wrong shape, NaN or inf; values outside the space are clipped) and makes the
controller act on it for the next control steps.
"""

from __future__ import annotations

from typing import Protocol

import gymnasium as gym

from handqp.control.controller import Controller
from handqp.envs.residual_action import ResidualAction
from handqp.envs.tip_position_action import TipPositionAction
from handqp.envs.torque_action import TorqueAction
from handqp.errors import InvalidInput
from handqp.hand_model import HandModel

__all__ = ["ACTION_TYPES", "ActionSpace", "make_action_space"]

ACTION_TYPES = ("torque", "tip-position", "residual")
"""Valid ``action_type`` names."""


class ActionSpace(Protocol):
    """What the environment needs of an action space (see the module)."""

    name: str
    space: gym.spaces.Box

    @property
    def controller(self) -> Controller:
        """The controller of the current episode."""

    def new_controller(self) -> Controller:
        """A fresh controller for a new episode."""

    def set(self, action: object) -> None:
        """Act on ``action`` from the next control step on."""


def make_action_space(name: str, hand: HandModel) -> ActionSpace:
    """The action space called ``name`` for ``hand``.

    Raises:
        InvalidInput: an unknown name.
    """
    if name == "torque":
        return TorqueAction(hand)
    if name == "tip-position":
        return TipPositionAction(hand)
    if name == "residual":
        return ResidualAction(hand)
    raise InvalidInput(f"unknown action_type {name!r}; valid: {', '.join(ACTION_TYPES)}")
