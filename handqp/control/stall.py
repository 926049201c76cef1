"""Stall: whether an approach phase's tip error has stopped shrinking."""

from __future__ import annotations

import math

__all__ = ["Stall"]


class Stall:
    """Watches a phase's stacked tip error [m] over simulated time [s].

    The error is *stalled* once it has not fallen more than ``improvement`` below its
    smallest value so far for ``window`` seconds: the tips have settled where the
    controller can bring them (a target beyond a joint limit, a finger against the
    arena wall) and waiting for the phase's timeout only repeats the attempt.

    Args:
        window: how long the error must stay without progress [s].
        improvement: the progress that counts [m].
    """

    def __init__(self, window: float, improvement: float) -> None:
        self.window = float(window)
        self.improvement = float(improvement)
        self.reset()

    def reset(self) -> None:
        """Forget the errors seen (a new phase)."""
        self._best = math.inf
        self._best_t = math.nan

    def update(self, error: float, t: float) -> bool:
        """Record this step's error at time t; True when the error is stalled."""
        if error < self._best - self.improvement:
            self._best = error
            self._best_t = t
            return False
        return t - self._best_t >= self.window
