"""Benchmark configurations (controllers) and stress variants (the world they face).

Every configuration sees the same trajectories for a given seed; a variant changes
the hand or the scene for all configurations alike. Every variant starts from the
official RRC 2021 conditions (``docs/official_world.md``): the MuJoCo scene's
defaults (official friction pairs, cube inertia, the 0.396 N m clip), the official
camera protocol for the cube pose, and the hand's torque limit at the simulator's
0.396 N m; ``exact-pose`` observes the true cube pose at every step instead.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from handqp.control.pid import PIDGains
from handqp.control.state_machine import StateMachineConfig
from handqp.errors import InvalidInput
from handqp.estimation import FrictionSettings, MassSettings
from handqp.hand_model import HandModel
from handqp.hands import trifingerpro
from handqp.rrc import world
from handqp.rrc.trajectory import GOAL_RADIUS, Trajectory, sample_trajectory

__all__ = [
    "CONFIGS",
    "DEFAULT_CONFIGS",
    "COMPARISON_CONFIGS",
    "VARIANTS",
    "ControllerConfig",
    "Variant",
    "variant_trajectory",
]


@dataclass(frozen=True)
class ControllerConfig:
    """A named controller: keyword arguments of :func:`make_controller`."""

    name: str
    inner: str
    grasp: str
    interpolation: str
    options: dict[str, object] = field(default_factory=dict)

    def controller_kwargs(self) -> dict[str, object]:
        """Arguments for :func:`handqp.control.controller.make_controller`."""
        return {
            "inner": self.inner,
            "grasp": self.grasp,
            "interpolation": self.interpolation,
            **self.options,
        }


QP_PLANNING_FRICTION = 1.0
"""The fingertip QP configurations' friction pyramid coefficient. The fingertip QP's
pyramid shapes the commanded tip forces (the PID's, not contact forces it plans), and
its default is the official tip-cube 0.5; in the official world (MuJoCo, seeds 0-9)
the benchmark's QP configurations score better at 1.0 (``docs/guides/qp_defaults.md``)."""

_QP: dict[str, object] = {"friction": QP_PLANNING_FRICTION}

CONFIGS: dict[str, ControllerConfig] = {
    c.name: c
    for c in (
        ControllerConfig("pinv-chuck", "pinv", "chuck", "linear"),
        ControllerConfig("pinv-triangle", "pinv", "triangle", "linear"),
        ControllerConfig("pinv-triangle-nointerp", "pinv", "triangle", "none"),
        ControllerConfig("pinv-chuck-nointerp", "pinv", "chuck", "none"),
        ControllerConfig("qp-triangle", "qp", "triangle", "linear", _QP),
        ControllerConfig("qp-chuck", "qp", "chuck", "linear", _QP),
        # the whole-hand QP (contact forces as variables) with the object-level carry;
        # its speed cap shapes the reference (docs/guides/wholehand.md)
        ControllerConfig(
            "wholehand-triangle",
            "wholehand",
            "triangle",
            "none",
            {"joint_damping": world.JOINT_DAMPING},
        ),
        # the same, adapting to the cube it holds: tip forces from the momentum
        # observer where the observation has none, the plan's mass and friction
        # estimated online (docs/guides/wholehand.md)
        ControllerConfig(
            "wholehand-adaptive",
            "wholehand",
            "triangle",
            "none",
            {
                "joint_damping": world.JOINT_DAMPING,
                "force_observer_gain": 200.0,
                "mass_estimation": MassSettings(),
                "friction_estimation": FrictionSettings(),
            },
        ),
        # ablations of the QP: the Cartesian metric ||J_i u - F_i||^2 with a 4-face
        # pyramid and equal slack weights, the Cartesian metric with the default pyramid
        # and weights, the QP without its grasp term, and with hard grasp rows
        ControllerConfig(
            "qp-triangle-cartesian",
            "qp",
            "triangle",
            "linear",
            {**_QP, "metric": "cartesian", "n_faces": 4, "friction_slack_weight": 1e5},
        ),
        ControllerConfig(
            "qp-triangle-cartesian8", "qp", "triangle", "linear", {**_QP, "metric": "cartesian"}
        ),
        ControllerConfig(
            "qp-triangle-nograsp", "qp", "triangle", "linear", {**_QP, "grasp_term": False}
        ),
        # the friction and normal-force rows nearly hard (1 N of violation costs what
        # 10 N m of torque change does; the default 1e-2 is soft)
        ControllerConfig(
            "qp-triangle-hardgrasp",
            "qp",
            "triangle",
            "linear",
            {**_QP, "friction_slack_weight": 1e2},
        ),
        # ablations of the chuck in the official world: the MoveToGoal gains of the
        # seed's public parameter files (k_p 0.75, k_into 0.22, k_i 0.005 against the
        # simulation defaults 0.5 / 0.18 / 0.002), faces chosen from the cube's yaw
        ControllerConfig(
            "pinv-chuck-seedgains",
            "pinv",
            "chuck",
            "linear",
            {"gains": PIDGains(k_p=0.75, k_into=0.22, k_i=0.005)},
        ),
        ControllerConfig("pinv-chuck-yaw", "pinv", "chuck", "linear", {"yaw_aware": True}),
        # the seed's perimeter variant: the triangle grasp beyond 0.12 m from the centre
        ControllerConfig("pinv-chuck-perimeter", "pinv", "chuck-perimeter", "linear"),
        # every attempt with the same (untouched) grasp plan
        ControllerConfig(
            "pinv-chuck-sameplan",
            "pinv",
            "chuck",
            "linear",
            {"state_machine": StateMachineConfig(plan_turns=(0.0,))},
        ),
    )
}
"""Every named controller configuration."""

DEFAULT_CONFIGS: tuple[str, ...] = ("pinv-chuck", "qp-chuck")
"""The configurations ``handqp bench`` runs by default: the seed's best simulated
controller and the QP on the same grasp and outer loop, so that their paired difference
is the inner map's doing."""

COMPARISON_CONFIGS: tuple[str, ...] = (
    "pinv-chuck",
    "pinv-triangle",
    "pinv-triangle-nointerp",
    "qp-triangle",
    "qp-chuck",
)
"""The seed's three simulated configurations and the QP with each grasp: the wider
comparison of ``docs/benchmarks.md`` (``--configs`` with these names)."""


@dataclass(frozen=True)
class Variant:
    """A stress variant.

    Attributes:
        name: label.
        torque_scale: factor on the torque limits of the hand (robot and controller).
        cube_mass: cube mass [kg].
        cube_friction: friction coefficient of the cube's surface (official 1.0; each
            contact with the cube has its product with the partner's coefficient,
            ``SceneConfig.pair_friction``).
        perimeter: sample goals in the outer ring 0.75 R .. R of the goal disc.
        camera: observe the cube through the official camera protocol (True) or the
            exact pose at every step (False).
        mass_range: (low, high) factors on ``cube_mass`` an episode's mass is drawn
            from, uniformly, reproducibly from its seed (None: ``cube_mass``).
        friction_range: the same for ``cube_friction`` (None: ``cube_friction``).
    """

    name: str
    torque_scale: float = 1.0
    cube_mass: float = world.CUBE_MASS
    cube_friction: float = world.CUBE_FRICTION
    perimeter: bool = False
    camera: bool = True
    mass_range: tuple[float, float] | None = None
    friction_range: tuple[float, float] | None = None

    def cube(self, seed: int) -> tuple[float, float]:
        """The cube mass [kg] and surface friction coefficient of episode ``seed``: the
        variant's, or drawn from its ranges with ``numpy.random.default_rng([seed,
        WORLD_STREAM])`` (a stream apart from the trajectory's and the perturbation's)."""
        mass, friction = self.cube_mass, self.cube_friction
        if self.mass_range is None and self.friction_range is None:
            return mass, friction
        rng = np.random.default_rng([seed, WORLD_STREAM])
        if self.mass_range is not None:
            mass *= float(rng.uniform(*self.mass_range))
        if self.friction_range is not None:
            friction *= float(rng.uniform(*self.friction_range))
        return mass, friction

    def hand(self) -> HandModel:
        """The TriFingerPro with this variant's torque limit."""
        # the official clip: the controller never plans with more than is applied
        return trifingerpro(tau_max=world.TORQUE_CLIP * self.torque_scale)

    @property
    def official_scene(self) -> bool:
        """True if the scene is the official one (the pybullet engine runs only these)."""
        return (
            self.cube_mass == world.CUBE_MASS
            and self.cube_friction == world.CUBE_FRICTION
            and self.camera
            and self.mass_range is None
            and self.friction_range is None
        )


WORLD_STREAM = 2
"""Second word of the seed ``[seed, 2]`` a randomised variant draws its cube from."""


VARIANTS: dict[str, Variant] = {
    v.name: v
    for v in (
        Variant("nominal"),
        Variant("torque-0.6", torque_scale=0.6),
        Variant("mass-2x", cube_mass=0.188),
        Variant("mu-0.5", cube_friction=0.5),
        Variant("perimeter", perimeter=True),
        Variant("exact-pose", camera=False),
        # domain randomisation: each episode's cube 0.6-1.6 x as heavy, its friction
        # 0.6-1.4 x, seen through the official camera protocol
        Variant("dr", mass_range=(0.6, 1.6), friction_range=(0.6, 1.4)),
    )
}
"""Stress variants selectable with ``--variant``."""


def variant_trajectory(variant: Variant, seed: int) -> Trajectory:
    """The trajectory of episode ``seed`` under ``variant`` (same for every config)."""
    if not isinstance(seed, int) or seed < 0:
        raise InvalidInput(f"seed must be a non-negative int, got {seed!r}")
    rng = np.random.default_rng(seed)
    trajectory = sample_trajectory(rng)
    if not variant.perimeter:
        return trajectory
    goals = trajectory.goals.copy()
    n = len(goals)
    radius = GOAL_RADIUS * np.sqrt(rng.uniform(0.75**2, 1.0, n))
    angle = rng.uniform(0.0, 2 * np.pi, n)
    goals[:, 0] = radius * np.cos(angle)
    goals[:, 1] = radius * np.sin(angle)
    return Trajectory(trajectory.start_steps.copy(), goals)
