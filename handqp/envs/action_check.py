"""Action check: an agent's action as the float64 vector an action space acts on."""

from __future__ import annotations

import numpy as np

from handqp.checks import all_finite
from handqp.errors import InvalidInput

__all__ = ["checked_action"]


def checked_action(action: object, size: int, what: str) -> np.ndarray:
    """``action`` as a new float64 array of shape (size,).

    Args:
        action: the agent's action (any array-like of numbers; float32 or float64).
        size: the number of values the action space has.
        what: the action space's name, for the message.

    Raises:
        InvalidInput: not numbers, the wrong shape, or a NaN or infinite value. The
            check runs before anything is simulated, so the episode can go on with a
            valid action.
    """
    try:
        array = np.array(action, dtype=float)
    except (TypeError, ValueError) as err:
        raise InvalidInput(
            f"{what} action must be {size} numbers, got {action!r:.80} ({err})"
        ) from err
    if array.shape != (size,):
        raise InvalidInput(f"{what} action must have shape ({size},), got shape {array.shape}")
    if not all_finite(array):
        raise InvalidInput(f"{what} action must be finite, got {array.tolist()}")
    return array
