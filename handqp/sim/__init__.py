"""MuJoCo simulation of a hand in the RRC arena: the only package that imports MuJoCo.

- :func:`build_scene` compiles the hand (from its URDF), arena and cube with MjSpec.
- :class:`Simulator` steps it like the RRC simulator (clip, damping, clip) and
  returns :class:`handqp.observation.Observation`; a :class:`CameraProtocol` (the
  official one: :data:`OFFICIAL_CAMERA`) decides how the cube pose is observed.
- :func:`make_simulator` builds the simulator of an engine by name: ``"mujoco"`` or
  ``"pybullet"`` (the official RRC simulator, :mod:`handqp.sim.pybullet`, optional
  extra ``handqp[pybullet]``).
- :class:`Perturbation`: sim-to-real effects (cube pose rate, delay and noise,
  mass and friction draws, actuator delay, torque noise) applied by the simulator.
- :func:`run_episode` drives any controller with ``reset(trajectory)`` /
  ``step(observation) -> torque`` and returns the log and summary.
"""

from handqp.sim.camera import OFFICIAL_CAMERA, CameraProtocol, CubeTracker
from handqp.sim.engine import ENGINES, make_simulator
from handqp.sim.episode import EpisodeLog, EpisodeResult, EpisodeSummary, run_episode
from handqp.sim.perturbation import Perturbation
from handqp.sim.scene import SceneConfig, build_scene
from handqp.sim.simulator import Simulator

__all__ = [
    "ENGINES",
    "OFFICIAL_CAMERA",
    "CameraProtocol",
    "CubeTracker",
    "EpisodeLog",
    "EpisodeResult",
    "EpisodeSummary",
    "Perturbation",
    "SceneConfig",
    "Simulator",
    "build_scene",
    "make_simulator",
    "run_episode",
]
