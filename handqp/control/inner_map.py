"""InnerMap: the interface from a Cartesian command to joint torques.

Both the seed's damped pseudo-inverse and the QP implement it; the outer loop
(PID, interpolation, grasps, state machine) is shared, so any difference between
controllers comes from the inner map alone.
"""

from __future__ import annotations

from enum import Enum
from typing import NamedTuple, Protocol

import numpy as np

from handqp.control.command import CartesianCommand
from handqp.hand_state import HandState

__all__ = ["InnerMap", "Status", "TorqueResult"]


class Status(str, Enum):
    """How an inner map obtained its torque: the one vocabulary of a step's outcome.

    A ``str`` enum: ``result.status == "ok"`` and ``"fallback" in result.status`` read
    as with plain strings.
    """

    OK = "ok"
    """The map's own torque, inside the limits as computed."""
    CLIPPED = "clipped"
    """The map's torque, clipped to the torque limits."""
    SLACK = "slack"
    """A QP torque for which the joint-limit rows needed slack beyond the map's
    tolerance: the limits could not be met (e.g. joints outside them)."""
    FALLBACK = "fallback"
    """The map could not compute its torque (a failed solve, a bad command): the
    clipped closed form, or zero torque when that is not finite."""
    INVALID_OBSERVATION = "invalid observation"
    """The observation could not be used: a safe torque (see
    :meth:`~handqp.control.hand_controller.HandController.step`)."""

    def __str__(self) -> str:
        return self.value


class TorqueResult(NamedTuple):
    """A torque command and how it was obtained.

    Attributes:
        tau: joint torque command, finite and inside the torque limits, shape (nv,) [N m].
        status: a :class:`Status`.
        clipped: True if clipping to the torque limits changed the torque.
        fallback: True if the inner map could not solve and used the clipped closed form.
        slack: largest constraint slack used by a QP (0 for the closed form).
        solve_time: time spent in the solver [s] (0 when no solver ran).
        detail: what went wrong, for the statuses other than OK and CLIPPED ("" else).
    """

    tau: np.ndarray
    status: Status = Status.OK
    clipped: bool = False
    fallback: bool = False
    slack: float = 0.0
    solve_time: float = 0.0
    detail: str = ""


class InnerMap(Protocol):
    """Maps the hand state and a Cartesian command to a torque."""

    def torque(self, state: HandState, command: CartesianCommand) -> TorqueResult:
        """Return the torque for this step; never raises inside the control loop."""
