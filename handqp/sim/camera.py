"""Camera protocol: how the cube pose reaches the controller in the official simulator.

``trifinger_simulation.TriFingerPlatform`` (2.0.0) renders a camera frame, and with it
the cube pose, every ``1 / camera_rate_fps = 0.1 s`` (100 steps at 1 kHz), and holds
each frame back ``camera_delay_steps = 90`` steps before the controller gets it. A
new frame is triggered only when none is in flight. At control step ``k`` the
controller therefore sees the true pose of step ``c``, the latest trigger step with
``c + 90 <= k`` (triggers at 0, 100, 200, ...), and before step 90 the pose of the
episode's start: the pose is 90 to 189 steps old, and steps 0 .. 189 all see the
initial pose. The official replay scores this delivered pose, not the true one.

:class:`CubeTracker` runs that schedule on any sequence of true poses, with optional
Gaussian noise on each captured pose (the real robot's tracker noise; the official
simulator has none).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from handqp.errors import InvalidInput
from handqp.rotations import quaternion_from_rotation_vector, quaternion_multiply

__all__ = ["OFFICIAL_CAMERA", "CameraProtocol", "CubeTracker"]


@dataclass(frozen=True)
class CameraProtocol:
    """When cube poses are captured and delivered, and how noisy they are.

    Attributes:
        update_interval_steps: control steps between two frame triggers (official:
            100, 10 Hz at 1 kHz).
        delay_steps: control steps between a frame's trigger and its delivery
            (official: 90).
        position_std_m: std of the Gaussian noise on each position axis [m]
            (official simulator: 0).
        orientation_std_rad: std of the Gaussian rotation vector composed with the
            true orientation [rad] (official simulator: 0).
    """

    update_interval_steps: int = 100
    delay_steps: int = 90
    position_std_m: float = 0.0
    orientation_std_rad: float = 0.0

    def __post_init__(self) -> None:
        for name, low in (("update_interval_steps", 1), ("delay_steps", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
                raise InvalidInput(f"{name} must be an int >= {low} [steps], got {value!r}")
        for name in ("position_std_m", "orientation_std_rad"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise InvalidInput(f"{name} must be a finite number >= 0, got {value!r}")

    @classmethod
    def with_robot_noise(cls, **fields: object) -> CameraProtocol:
        """The official schedule with the tracker noise of
        :class:`~handqp.sim.perturbation.Perturbation`'s defaults: 1 mm per position
        axis and 0.02 rad per rotation-vector axis (handqp's estimate of the real
        robot's tracker; the RRC publishes no figure)."""
        values: dict[str, object] = {"position_std_m": 0.001, "orientation_std_rad": 0.02}
        values.update(fields)
        return cls(**values)  # type: ignore[arg-type]

    @property
    def noisy(self) -> bool:
        """True if captured poses get noise (an rng is needed)."""
        return self.position_std_m > 0 or self.orientation_std_rad > 0


OFFICIAL_CAMERA = CameraProtocol()
"""The official simulator's protocol: 100-step interval, 90-step delay, no noise."""


class CubeTracker:
    """Runs a :class:`CameraProtocol` on the true cube poses of an episode.

    Call :meth:`reset` with the initial pose, then :meth:`observe` once per control
    step ``k = 0, 1, 2, ...`` with the true pose of that step; it returns the pose
    the controller sees at step ``k``.

    Args:
        protocol: the schedule and noise.
        rng: the generator of the noise draws (required when the protocol is noisy).
    """

    def __init__(self, protocol: CameraProtocol, rng: np.random.Generator | None = None) -> None:
        if not isinstance(protocol, CameraProtocol):
            raise InvalidInput(f"protocol must be a CameraProtocol, got {protocol!r}")
        if protocol.noisy and not isinstance(rng, np.random.Generator):
            raise InvalidInput(
                f"a noisy camera protocol needs rng=numpy.random.default_rng(seed), got {rng!r}"
            )
        self.protocol = protocol
        self.rng = rng
        self._next_trigger = 0
        self._ready_at: int | None = None
        pose = _pose_copy((np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0])))
        # (observed, true) pose of the frame on its way; the last delivered ones
        self._in_flight: tuple[_Pose, _Pose] = (pose, pose)
        self._delivered: _Pose = pose
        self._delivered_true: _Pose = pose
        self._in_flight_step = 0
        self.delivered_step = 0
        """The control step at which the pose delivered last was captured."""

    def reset(self, position: np.ndarray, orientation: np.ndarray) -> None:
        """Start an episode: the initial pose [m], (x, y, z, w) is what is seen first
        (without noise, as in the official platform)."""
        pose = _pose_copy((position, orientation))
        self._next_trigger = 0
        self._ready_at = None
        self._in_flight = (pose, pose)
        self._delivered = pose
        self._delivered_true = pose
        self._in_flight_step = 0
        self.delivered_step = 0

    def observe(
        self, k: int, position: np.ndarray, orientation: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The pose seen at step ``k`` given the true pose of step ``k`` (copies)."""
        return _pose_copy(self.advance(k, lambda: (position, orientation)))

    def advance(self, k: int, true_pose: Callable[[], _Pose]) -> _Pose:
        """:meth:`observe` at step ``k``, without copies: ``true_pose()`` gives the true
        pose of step ``k`` (centre [m], quaternion (x, y, z, w)) and is called only at a
        capture, every ``update_interval_steps``; the pose returned is the tracker's
        own arrays, to be copied before anyone may write them."""
        protocol = self.protocol
        if self._ready_at is None and k >= self._next_trigger:
            true = _pose_copy(true_pose())
            self._in_flight = (self._noisy(true), true)
            self._in_flight_step = k
            self._next_trigger += protocol.update_interval_steps
            self._ready_at = k + protocol.delay_steps
        if self._ready_at is not None and k >= self._ready_at:
            self._delivered, self._delivered_true = self._in_flight
            self.delivered_step = self._in_flight_step
            self._ready_at = None
        return self._delivered

    @property
    def delivered_true_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The noise-free version of the pose delivered last (what the official task
        scores): centre [m] and quaternion (x, y, z, w)."""
        return _pose_copy(self._delivered_true)

    @property
    def delivered_true_position(self) -> np.ndarray:
        """The centre of :attr:`delivered_true_pose` [m] (a copy)."""
        return self._delivered_true[0].copy()

    def _noisy(self, pose: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        protocol = self.protocol
        if not protocol.noisy:
            return pose
        rng = self.rng
        assert rng is not None  # checked in __init__
        position = pose[0] + rng.normal(0.0, protocol.position_std_m, 3)
        rotation = rng.normal(0.0, protocol.orientation_std_rad, 3)
        quaternion = quaternion_multiply(pose[1], quaternion_from_rotation_vector(rotation))
        return position, quaternion / np.linalg.norm(quaternion)


_Pose = tuple[np.ndarray, np.ndarray]
"""A cube pose: centre [m] and quaternion (x, y, z, w)."""


def _pose_copy(pose: _Pose) -> _Pose:
    return (
        np.array(pose[0], dtype=float, copy=True),
        np.array(pose[1], dtype=float, copy=True),
    )
