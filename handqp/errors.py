"""Exceptions raised by handqp.

Every error handqp raises derives from :class:`HandQPError`, and each message says
what was wrong and what would be valid.
"""

from __future__ import annotations


class HandQPError(Exception):
    """Root of all handqp errors."""


class HandQPWarning(UserWarning):
    """Root of handqp's warnings: something works, but not as the user may expect."""


class InvalidFrame(HandQPError):
    """A frame name is not in the robot model."""

    def __init__(self, frame: str, available: list[str]) -> None:
        self.frame = frame
        self.available = list(available)
        super().__init__(
            f"frame {frame!r} is not in the model; available frames: {', '.join(self.available)}"
        )


class InvalidInput(HandQPError):
    """An array or value has the wrong shape, dtype or a non-finite entry."""


class InvalidLimits(HandQPError):
    """Joint, velocity or torque limits are inconsistent."""


class InvalidTrajectory(HandQPError):
    """A goal trajectory breaks one of the RRC 2021 rules."""


class EmptyTrajectory(InvalidTrajectory):
    """The trajectory has no waypoint."""


class FirstTimeNotZero(InvalidTrajectory):
    """The first waypoint does not start at step 0."""


class NonIncreasingTime(InvalidTrajectory):
    """Waypoint start steps are not strictly increasing."""


class GoalOutOfRange(InvalidTrajectory):
    """A goal lies outside the RRC 2021 goal space."""


class ControllerError(HandQPError):
    """A controller raised or returned an invalid torque during an episode.

    The partial episode log is kept in :attr:`log`.
    """

    def __init__(self, message: str, step: int, log: object = None) -> None:
        self.step = step
        self.log = log
        super().__init__(message)


class SolverNotFound(HandQPError):
    """A QP backend name is unknown or its package is not installed."""


class EngineNotAvailable(HandQPError):
    """A simulation engine's optional dependency is not installed (the message names
    the pip command)."""


class TimestepMismatch(HandQPError):
    """Physics and control time steps do not divide each other."""


class NoSolutionFound(HandQPError):
    """A QP backend failed or returned no usable solution; :attr:`problem` keeps the QP."""

    def __init__(self, message: str, problem: object = None, status: str = "") -> None:
        self.problem = problem
        self.status = status
        super().__init__(message)


class OutputError(HandQPError):
    """An output file or folder cannot be written (missing, a file, read-only, disk full)."""


class InvalidLogFile(HandQPError):
    """An episode log file (``.npz``) is missing, damaged, or has wrong keys, shapes or dtypes."""


class DamagedEpisodeFile(HandQPError):
    """A stored benchmark episode (``seed<N>.json``) cannot be read or is incomplete."""


class FolderLocked(HandQPError):
    """Another ``handqp bench`` holds the lock on the output folder."""


class WorkerLost(HandQPError):
    """A benchmark worker process died (killed, out of memory) before returning."""
