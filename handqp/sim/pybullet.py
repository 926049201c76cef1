"""PyBullet engine: the official RRC 2021 simulator behind handqp's simulator interface.

:class:`PyBulletSimulator` drives ``trifinger_simulation.TriFingerPlatform`` (the
package ``trifinger-simulation`` 2.0.0 on PyBullet 3.2.7, ``pip install
'handqp[pybullet]'``) with the calls the official evaluation makes, and returns
:class:`~handqp.observation.Observation` like :class:`~handqp.sim.Simulator`:

- each :meth:`~PyBulletSimulator.step` is one ``append_desired_action`` (torque
  only: the platform clips it to 0.396 N m, adds its damping, clips again, and steps
  Bullet once);
- the observation is what the platform delivers at that time index: the robot state
  from *before* the action ran (one step old, as on the real robot), the camera's cube
  pose (refreshed every 100 steps, 90 steps late, see :mod:`handqp.sim.camera`) and
  the scalar tip sensor (``tip_force_sensor``; ``tip_forces`` and ``contact_torque``
  are None, the platform has neither);
- :meth:`~PyBulletSimulator.scored_cube_position` is the pose the official replay
  passes to ``move_cube_on_trajectory.evaluate_state``, so an episode's reward is the
  official one.

Every :meth:`~PyBulletSimulator.reset` builds a new platform (the platform has no
reset). The platform deep-copies a log entry per step; the entries are dropped
instead of kept (an episode would hold 120 000 of them), which changes neither
physics nor observations (``docs/official_world.md`` has the measured costs).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from handqp.errors import EngineNotAvailable, InvalidInput
from handqp.hand_model import HandModel
from handqp.observation import Observation
from handqp.rrc.world import CUBE_HALF_SIZE
from handqp.sim.camera import OFFICIAL_CAMERA
from handqp.sim.episode_start import Vector, cube_start_position

__all__ = ["PyBulletSimulator", "pybullet_available"]

_INSTALL = "pip install 'handqp[pybullet]' (trifinger-simulation 2.0.0, pybullet 3.2.7)"


def pybullet_available() -> bool:
    """True if the official simulator (``trifinger_simulation``) can be imported."""
    try:
        import trifinger_simulation  # noqa: F401
    except ImportError:
        return False
    return True


class _DroppedEntries(list):
    """A list that keeps nothing: the platform's per-step log entries go here."""

    def append(self, entry: object) -> None:  # noqa: D102
        del entry


class PyBulletSimulator:
    """The TriFingerPro in the official RRC simulator, stepped one action at a time.

    Args:
        hand: the TriFingerPro model the controller uses (9 joints; its URDF is the
            one the platform loads, from robot-properties-fingers).
        time_step: physics and control time step [s] (official: 0.001).

    Raises:
        EngineNotAvailable: ``trifinger_simulation`` is not installed.
        InvalidInput: the hand is not a 9-joint, 3-finger hand.
    """

    engine = "pybullet"
    perturbation = None
    camera = OFFICIAL_CAMERA
    tip_sensor = "scalar"

    def __init__(self, hand: HandModel, time_step: float = 0.001) -> None:
        try:
            from trifinger_simulation import trifinger_platform
            from trifinger_simulation.tasks import move_cube
        except ImportError as err:
            raise EngineNotAvailable(
                f"the pybullet engine needs the official simulator: {_INSTALL}"
            ) from err
        if hand.nv != 9 or hand.n_fingers != 3:
            raise InvalidInput(
                f"the pybullet engine simulates the TriFingerPro (9 joints, 3 fingers); "
                f"got {hand.name!r} with {hand.nv} joints, {hand.n_fingers} fingers"
            )
        if not (isinstance(time_step, (int, float)) and math.isfinite(time_step) and time_step > 0):
            raise InvalidInput(f"time_step must be a finite number > 0 [s], got {time_step!r}")
        self._platform_module = trifinger_platform
        self._pose_type = move_cube.Pose
        self.hand = hand
        self.control_dt = float(time_step)
        self._platform: Any = None
        self._t = -1
        self.step_count = 0

    @property
    def platform(self):  # noqa: ANN201 (trifinger_simulation is optional)
        """The running ``TriFingerPlatform`` (after :meth:`reset`)."""
        if self._platform is None:
            raise InvalidInput("call reset() before using the pybullet simulator")
        return self._platform

    @property
    def time(self) -> float:
        """Simulated time since reset [s]."""
        return self.step_count * self.control_dt

    def reset(
        self, q: Vector | None = None, cube_position: Vector | None = None, cube_yaw: float = 0.0
    ) -> Observation:
        """A new platform with the hand at ``q`` (default pose if None) and the cube at
        ``cube_position`` [m] (default: the task's (0, 0, 0.0325)) turned by
        ``cube_yaw`` [rad]; returns the observation of time index 0."""
        q = self.hand.q_default if q is None else self.hand.check_vector(q, "q")
        position = cube_start_position(cube_position, [0.0, 0.0, CUBE_HALF_SIZE])
        orientation = np.array([0.0, 0.0, math.sin(cube_yaw / 2), math.cos(cube_yaw / 2)])
        self._close()
        platform = self._platform_module.TriFingerPlatform(
            visualization=False,
            initial_robot_position=np.array(q, dtype=float),  # type: ignore[arg-type]
            initial_object_pose=self._pose_type(position=position, orientation=orientation),
            time_step_s=self.control_dt,
        )
        platform._action_log["actions"] = _DroppedEntries()
        self._platform = platform
        self._t = 0
        self.step_count = 0
        return self._observation(0, 0)

    def step(self, tau: np.ndarray) -> Observation:
        """Append ``tau`` [N m] as the next action and return the observation the
        platform gives at its time index."""
        platform = self.platform
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (9,) or not np.all(np.isfinite(tau)):
            raise InvalidInput(f"torque must be finite with shape (9,), got {tau!r}")
        self._t = platform.append_desired_action(platform.Action(torque=tau))
        self.step_count += 1
        return self._observation(self._t, self.step_count)

    def _observation(self, t: int, step: int) -> Observation:
        platform = self.platform
        robot = platform.get_robot_observation(t)
        pose = platform.get_camera_observation(t).object_pose
        return Observation(
            t=step * self.control_dt,
            step=step,
            q=np.array(robot.position, dtype=float),
            dq=np.array(robot.velocity, dtype=float),
            tau=np.array(robot.torque, dtype=float),
            cube_position=np.array(pose.position, dtype=float),
            cube_orientation=np.array(pose.orientation, dtype=float),
            tip_forces=None,
            contact_torque=None,
            tip_force_sensor=np.array(robot.tip_force, dtype=float),
        )

    def observe(self) -> Observation:
        """The observation of the current time index (no state change)."""
        return self._observation(self._t, self.step_count)

    def cube_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The true cube pose now: centre [m] and quaternion (x, y, z, w)."""
        position, orientation = self.platform.cube.get_state()
        return np.array(position, dtype=float), np.array(orientation, dtype=float)

    def scored_cube_position(self) -> np.ndarray:
        """The cube position the official replay scores at the current time index
        (the camera's filtered pose) [m]."""
        pose = self.platform.get_camera_observation(self._t).filtered_object_pose
        return np.array(pose.position, dtype=float)

    def set_goal_marker(self, position: np.ndarray) -> None:
        """No goal marker in this engine (nothing is rendered)."""

    def _close(self) -> None:
        if self._platform is not None:
            self._platform.simfinger._disconnect_from_pybullet()
            self._platform = None

    def __del__(self) -> None:
        try:
            self._close()
        except (AttributeError, ImportError, TypeError):  # interpreter shutdown
            pass
