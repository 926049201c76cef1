"""ResidualInnerMap: the whole-hand inner map with an offset on the carry's reference.

It wraps the inner map of the ``wholehand-triangle`` controller. On a held step (the
command is an :class:`~handqp.control.object_command.ObjectCommand` with an
acceleration reference), the command it passes on has ``acceleration + offset`` and
``max(squeeze + squeeze_offset, 0)``; every other command passes unchanged. With
zero offsets the wrapped map receives the same numbers (x + 0.0 == x), so the
controller is the benchmark's, step for step.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from handqp.control.inner_map import TorqueResult
from handqp.control.object_command import ObjectCommand
from handqp.hand_state import HandState

__all__ = ["ResidualInnerMap"]


class ResidualInnerMap:
    """An inner map that offsets the object command of held steps, then calls ``inner``.

    Args:
        inner: the whole-hand inner map (any object with ``torque(state, command)``).

    Attributes:
        acceleration_offset: added to the cube-acceleration reference, shape (3,)
            [m/s^2].
        squeeze_offset: added to every finger's squeeze target [N].
        held_steps: held steps since the last :meth:`reset` (steps the offsets acted on).
    """

    def __init__(self, inner: object) -> None:
        self.inner = inner
        self.acceleration_offset = np.zeros(3)
        self.squeeze_offset = 0.0
        self.held_steps = 0

    def __getattr__(self, name: str) -> object:
        """Every other attribute (``last_plan``, ``stats``, ...) is the wrapped map's."""
        if name == "inner":  # not set yet (unpickling): no recursion
            raise AttributeError(name)
        return getattr(self.inner, name)

    def reset(self) -> None:
        """Reset the wrapped map and the held-step count (the offsets stay)."""
        reset = getattr(self.inner, "reset", None)
        if callable(reset):
            reset()
        self.held_steps = 0

    def torque(self, state: HandState, command: object) -> TorqueResult:
        """The wrapped map's torque for the offset command."""
        if isinstance(command, ObjectCommand) and command.acceleration is not None:
            self.held_steps += 1
            command = dataclasses.replace(
                command,
                acceleration=command.acceleration + self.acceleration_offset,
                squeeze=np.maximum(command.squeeze + self.squeeze_offset, 0.0),
            )
        return self.inner.torque(state, command)  # type: ignore[attr-defined,no-any-return]
