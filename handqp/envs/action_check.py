"""Action check: an agent's action as the float64 vector an action space acts on."""

from __future__ import annotations

import numpy as np

from handqp.errors import InvalidInput
from handqp.linalg import clip_finite

__all__ = ["clipped_action"]


def clipped_action(action: object, low: np.ndarray, high: np.ndarray, what: str) -> np.ndarray:
    """``action`` as a new float64 array, clipped to the action space's bounds.

    Args:
        action: the agent's action (any array-like of numbers; float32 or float64).
        low, high: the bounds, float64 arrays of the space's shape (size,) (in the
            action's units).
        what: the action space's name, for the message.

    Raises:
        InvalidInput: not numbers, the wrong shape, or a NaN or infinite value. The
            check runs before anything is simulated, so the episode can go on with a
            valid action.
    """
    size = low.shape[0]
    try:
        array = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise InvalidInput(
            f"{what} action must be {size} numbers, got {action!r:.80} ({err})"
        ) from err
    if array.shape != (size,):
        raise InvalidInput(f"{what} action must have shape ({size},), got shape {array.shape}")
    out = np.empty(size)
    if not clip_finite(array, low, high, out):
        raise InvalidInput(f"{what} action must be finite, got {array.tolist()}")
    return out
