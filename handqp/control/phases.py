"""The phases of the seed's grasp state machine and the conditions that end them.

Phases and exits (seed: ``python/cpc/states/base_states.py`` and
``python/cpc/state_machine.py`` of madan96/benchmark-rrc); tip errors are the norm of
the stacked (3 m,) tip error vector, times are simulated time [s]:

=============  =====================================  ===========================
phase          exit to the next phase                 failure (back to GoToInit)
=============  =====================================  ===========================
GoToInit       tip error to the init tips < 2 cm, or  (none)
               a 5 s timeout (on to Align)
Align          tip error to the above targets < 2 cm  timeout 5 s
Lower          tip error to the lowered targets < 1   timeout 5 s
               cm
Into           every tip force above a threshold on   timeout 10 s
               more than 50 steps (see below)
MoveToGoal     (stays)                                drop: 5 failing checks in a
                                                      row
=============  =====================================  ===========================

Align and Lower also end short of their tolerance once the error is below 5 cm and
has stalled (no 1 mm of progress for 0.5 s, :mod:`handqp.control.stall`): near the
arena edge their targets can lie beyond a joint limit.

:class:`StateMachineConfig` holds every tolerance and timeout of the table;
:class:`~handqp.control.state_machine.GraspStateMachine` applies them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import numpy as np

from handqp.checks import check_nonnegative
from handqp.errors import InvalidInput

__all__ = [
    "FRESH_PLAN_TURNS",
    "TRIFINGERPRO_INIT_TIP_POSITIONS",
    "Phase",
    "StateMachineConfig",
]

TRIFINGERPRO_INIT_TIP_POSITIONS = np.array(
    [
        [0.019881, 0.0505, 0.14701],
        [0.033794, -0.042467, 0.14701],
        [-0.053675, -0.008033, 0.14701],
    ]
)
"""TriFingerPro tip positions at the seed's init pose q = [0.5, 1.2, -2.4] per finger,
world frame, shape (3, 3) [m] (forward kinematics of the robot-properties-fingers URDF)."""


FRESH_PLAN_TURNS = (0.0, 0.5 * math.pi, -0.5 * math.pi, math.pi)
"""Turns of the grasp pattern [rad] of successive attempts after failures."""


class Phase(str, Enum):
    """The phases of the grasp state machine (their values name them in logs)."""

    GO_TO_INIT = "go_to_init"
    ALIGN = "align"
    LOWER = "lower"
    INTO = "into"
    MOVE_TO_GOAL = "move_to_goal"


@dataclass(frozen=True)
class StateMachineConfig:
    """Exit conditions and timeouts of
    :class:`~handqp.control.state_machine.GraspStateMachine`.

    Attributes:
        init_tolerance: GoToInit ends when the stacked tip error is below this [m].
        align_tolerance: Align ends below this stacked tip error [m].
        lower_tolerance: Lower ends below this stacked tip error [m].
        into_force_threshold: a step counts as "squeezing" when every tip contact force
            (norm of a vector, or the normal force) exceeds this [N]. The seed used
            0.04 on the RRC's uncalibrated scalar tip sensor (after subtracting its
            value at the end of GoToInit); 0.1 N of contact force is this package's
            choice.
        into_confirm_steps: Into ends after more than this many squeezing steps (not
            necessarily consecutive, as in the seed), or, without force information,
            as many touching steps.
        into_contact_tolerance: without force information, a step counts as
            "touching" when every tip's gap to its planned face is below this [m]
            (4 mm: in the official simulator the fingertip mesh stops about 2 mm
            beyond the tip sphere's radius; in MuJoCo the gap goes below zero).
        go_to_init_timeout: GoToInit moves on to Align after this long [s].
        plan_turns: turns of the grasp pattern [rad] of the attempts after 0, 1, 2, ...
            failures in a row (cycled); ``(0.0,)`` retries the same plan.
        stall_tolerance: Align and Lower also end when their stacked tip error is below
            this [m] and has stalled (:class:`~handqp.control.stall.Stall`): the tips
            settle short of targets they cannot reach, e.g. near the arena wall with a
            joint at its limit (0: off).
        stall_window: the error has stalled once it has not fallen for this long [s].
        stall_improvement: the fall of the error that counts as progress [m].
        align_timeout: Align gives up after this long [s].
        lower_timeout: Lower gives up after this long [s].
        into_timeout: Into gives up after this long [s].
        drop_centroid_tolerance: drop check, centroid distance bound [m].
        drop_frobenius_tolerance: drop check, Frobenius norm bound of the (m, 3) tip
            difference [m].
        drop_steps: this many failing drop checks in a row mean a drop.
    """

    init_tolerance: float = 0.02
    align_tolerance: float = 0.02
    lower_tolerance: float = 0.01
    into_force_threshold: float = 0.1
    into_confirm_steps: int = 50
    into_contact_tolerance: float = 0.004
    go_to_init_timeout: float = 5.0
    plan_turns: tuple[float, ...] = FRESH_PLAN_TURNS
    stall_tolerance: float = 0.05
    stall_window: float = 0.5
    stall_improvement: float = 0.001
    align_timeout: float = 5.0
    lower_timeout: float = 5.0
    into_timeout: float = 10.0
    drop_centroid_tolerance: float = 0.07
    drop_frobenius_tolerance: float = 0.10
    drop_steps: int = 5

    def timeout(self, phase: Phase) -> float | None:
        """How long ``phase`` may last [s] (None: no timeout, MoveToGoal)."""
        return {
            Phase.GO_TO_INIT: self.go_to_init_timeout,
            Phase.ALIGN: self.align_timeout,
            Phase.LOWER: self.lower_timeout,
            Phase.INTO: self.into_timeout,
        }.get(phase)

    def __post_init__(self) -> None:
        """Validate every field."""
        for name in (
            "init_tolerance",
            "align_tolerance",
            "lower_tolerance",
            "into_force_threshold",
            "into_contact_tolerance",
            "go_to_init_timeout",
            "stall_tolerance",
            "stall_window",
            "stall_improvement",
            "align_timeout",
            "lower_timeout",
            "into_timeout",
            "drop_centroid_tolerance",
            "drop_frobenius_tolerance",
        ):
            check_nonnegative(name, getattr(self, name))
        turns = self.plan_turns
        if (
            not isinstance(turns, tuple)
            or not turns
            or not all(isinstance(a, (int, float)) and math.isfinite(a) for a in turns)
        ):
            raise InvalidInput(
                f"plan_turns must be a non-empty tuple of angles [rad], got {turns!r}"
            )
        for name in ("into_confirm_steps", "drop_steps"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise InvalidInput(f"{name} must be an int >= 1 [steps], got {value!r}")
