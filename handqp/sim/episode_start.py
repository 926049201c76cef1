"""The start of an episode in every engine: the cube's start position, checked.

:class:`~handqp.sim.Simulator` and :class:`~handqp.sim.pybullet.PyBulletSimulator`
take the same ``reset(q, cube_position, cube_yaw)`` arguments.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from handqp.errors import InvalidInput

__all__ = ["Vector", "cube_start_position"]

Vector = Sequence[float] | np.ndarray
"""A vector argument: a sequence of numbers or an array."""


def cube_start_position(cube_position: Vector | None, default: Sequence[float]) -> np.ndarray:
    """The cube's start position [m] as a float array of shape (3,): ``cube_position``,
    or ``default`` when it is None.

    Raises:
        InvalidInput: ``cube_position`` is not 3 finite numbers.
    """
    position = (
        np.array(default, dtype=float)
        if cube_position is None
        else np.asarray(cube_position, dtype=float)
    )
    if position.shape != (3,) or not np.all(np.isfinite(position)):
        raise InvalidInput(f"cube_position must be 3 finite numbers, got {cube_position}")
    return position
