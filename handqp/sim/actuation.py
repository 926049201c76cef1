"""The RRC simulator's actuation: the commanded torque clipped, damped and clipped again.

Per physics step the commanded torque is clipped to the torque limits, the RRC's joint
damping ``-kd * dq`` is added, and the sum is clipped again (as in the RRC simulator).
The per-step kernels replace some ten numpy calls on 9-element arrays (each costs
about what its arithmetic does); numba compiles them once per installation
(``cache=True``). Each clip is :func:`handqp.linalg.clip`
(``np.minimum(np.maximum(x, low), high)``, bit for bit).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from handqp.linalg import clip, clip_finite

__all__ = ["apply_torque", "damped_command"]


@njit(cache=True)
def damped_command(
    applied: np.ndarray,
    damping: np.ndarray,
    dq: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    out: np.ndarray,
) -> None:
    """out = (applied - damping * dq) clipped to [low, high]: the RRC's damped command."""
    for i in range(applied.shape[0]):
        out[i] = clip(applied[i] - damping[i] * dq[i], low[i], high[i])


@njit(cache=True)
def apply_torque(
    tau: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    damping: np.ndarray,
    dq: np.ndarray,
    applied: np.ndarray,
    command: np.ndarray,
) -> bool:
    """applied = tau clipped to [low, high] and command = its damped command (see
    :func:`damped_command`) if every entry of tau is finite; else False, and neither
    is touched."""
    if not clip_finite(tau, low, high, applied):
        return False
    damped_command(applied, damping, dq, low, high, command)
    return True
