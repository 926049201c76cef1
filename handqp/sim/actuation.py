"""The RRC simulator's actuation: the commanded torque clipped, damped and clipped again.

Per physics step the commanded torque is clipped to the torque limits, the RRC's joint
damping ``-kd * dq`` is added, and the sum is clipped again (as in the RRC simulator).
The per-step kernels replace some ten numpy calls on 9-element arrays (each costs
about what its arithmetic does); numba compiles them once per installation
(``cache=True``). Each clip is ``np.minimum(np.maximum(x, low), high)``, bit for bit:
the bound replaces x only when x lies beyond it.
"""

from __future__ import annotations

import numpy as np
from numba import njit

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
        x = applied[i] - damping[i] * dq[i]
        if x < low[i]:
            x = low[i]
        if x > high[i]:
            x = high[i]
        out[i] = x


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
    n = tau.shape[0]
    for i in range(n):
        if not np.isfinite(tau[i]):
            return False
    for i in range(n):
        x = tau[i]
        if x < low[i]:
            x = low[i]
        if x > high[i]:
            x = high[i]
        applied[i] = x
    damped_command(applied, damping, dq, low, high, command)
    return True
