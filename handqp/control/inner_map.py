"""InnerMap: the interface from a Cartesian command to joint torques.

Both the seed's damped pseudo-inverse and the QP implement it; the outer loop
(PID, interpolation, grasps, state machine) is shared, so any difference between
controllers comes from the inner map alone.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from handqp.control.command import CartesianCommand
from handqp.hand_state import HandState

__all__ = ["InnerMap", "TorqueResult"]


@dataclass(frozen=True)
class TorqueResult:
    """A torque command and how it was obtained.

    Attributes:
        tau: joint torque command, finite and inside the torque limits, shape (nv,) [N m].
        status: "ok", or what went wrong ("clipped", "fallback: ...").
        clipped: True if clipping to the torque limits changed the torque.
        fallback: True if the inner map could not solve and used the clipped closed form.
        slack: largest constraint slack used by a QP (0 for the closed form).
        solve_time: time spent in the solver [s] (0 when no solver ran).
    """

    tau: np.ndarray
    status: str = "ok"
    clipped: bool = False
    fallback: bool = False
    slack: float = 0.0
    solve_time: float = 0.0

    @classmethod
    def _make(
        cls,
        tau: np.ndarray,
        status: str = "ok",
        clipped: bool = False,
        fallback: bool = False,
        slack: float = 0.0,
        solve_time: float = 0.0,
    ) -> TorqueResult:
        """The same result as ``TorqueResult(...)``, built for the control loop.

        The generated ``__init__`` of a frozen dataclass sets each field through
        ``object.__setattr__``; an inner map returns one result per control step, so it
        fills the instance dictionary directly instead (a fraction of the cost).
        """
        result = object.__new__(cls)
        fields = result.__dict__
        fields["tau"] = tau
        fields["status"] = status
        fields["clipped"] = clipped
        fields["fallback"] = fallback
        fields["slack"] = slack
        fields["solve_time"] = solve_time
        return result


class InnerMap(Protocol):
    """Maps the hand state and a Cartesian command to a torque."""

    def torque(self, state: HandState, command: CartesianCommand) -> TorqueResult:
        """Return the torque for this step; never raises inside the control loop."""
