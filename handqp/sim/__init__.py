"""MuJoCo simulation of a hand in the RRC arena: the only package that imports MuJoCo.

- :func:`build_scene` compiles the hand (from its URDF), arena and cube with MjSpec.
- :class:`Simulator` steps it like the RRC simulator (clip, damping, clip) and
  returns :class:`handqp.observation.Observation`.
- :class:`Perturbation`: sim-to-real effects (cube pose rate, delay and noise,
  mass and friction draws, actuator delay, torque noise) applied by the simulator.
- :func:`run_episode` drives any controller with ``reset(trajectory)`` /
  ``step(observation) -> torque`` and returns the log and summary.
"""

from handqp.sim.episode import EpisodeLog, EpisodeResult, EpisodeSummary, run_episode
from handqp.sim.perturbation import Perturbation
from handqp.sim.scene import SceneConfig, build_scene
from handqp.sim.simulator import RRC_JOINT_DAMPING, Simulator

__all__ = [
    "RRC_JOINT_DAMPING",
    "EpisodeLog",
    "EpisodeResult",
    "EpisodeSummary",
    "Perturbation",
    "SceneConfig",
    "Simulator",
    "build_scene",
    "run_episode",
]
