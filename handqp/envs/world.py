"""World: the scene an environment episode runs in, by name.

A world name is a benchmark variant of :data:`~handqp.bench.configs.VARIANTS`
(``"nominal"`` is the official RRC 2021 scene with the official camera protocol;
``"dr"`` draws each episode's cube mass and friction from its seed), and
``"<variant>+perturb"`` runs that variant under the default sim-to-real perturbation
(:meth:`~handqp.sim.perturbation.Perturbation.around_cube`), as ``handqp bench
--variant <variant> --perturb`` does. Each episode's simulator is the benchmark's
(:func:`~handqp.sim.engine.benchmark_simulator`), with the perturbation drawn from the
benchmark's generator of that seed (:func:`~handqp.bench.episode_job.perturbation_rng`).
"""

from __future__ import annotations

from dataclasses import dataclass

from handqp.bench.configs import VARIANTS, Variant, variant_trajectory
from handqp.bench.episode_job import perturbation_rng
from handqp.errors import InvalidInput
from handqp.hand_model import HandModel
from handqp.rrc.trajectory import Trajectory
from handqp.sim.engine import benchmark_simulator
from handqp.sim.simulator import Simulator

__all__ = ["PERTURB_SUFFIX", "World", "world_names"]

PERTURB_SUFFIX = "+perturb"
"""Suffix of a world name that adds the default perturbation."""


def world_names() -> list[str]:
    """Every valid world name: each variant, alone and with :data:`PERTURB_SUFFIX`."""
    return [*VARIANTS, *(name + PERTURB_SUFFIX for name in VARIANTS)]


@dataclass(frozen=True)
class World:
    """A benchmark variant, perturbed or not.

    Attributes:
        variant: the :class:`~handqp.bench.configs.Variant`.
        perturb: run under the default perturbation.
    """

    variant: Variant
    perturb: bool = False

    @classmethod
    def named(cls, name: str) -> World:
        """The world called ``name`` (see the module).

        Raises:
            InvalidInput: an unknown name; the message lists the valid ones.
        """
        if not isinstance(name, str):
            raise InvalidInput(f"world must be a name (str), got {name!r}")
        base, perturb = name, False
        if name.endswith(PERTURB_SUFFIX):
            base, perturb = name[: -len(PERTURB_SUFFIX)], True
        if base not in VARIANTS:
            raise InvalidInput(f"unknown world {name!r}; valid: {', '.join(world_names())}")
        return cls(VARIANTS[base], perturb)

    @property
    def name(self) -> str:
        """The world's name."""
        return self.variant.name + (PERTURB_SUFFIX if self.perturb else "")

    def hand(self) -> HandModel:
        """The TriFingerPro with the variant's torque limit."""
        return self.variant.hand()

    def simulator(self, hand: HandModel, seed: int) -> Simulator:
        """The MuJoCo simulator of episode ``seed`` in this world (the benchmark's: in a
        randomised variant such as ``"dr"``, with the cube drawn for ``seed``)."""
        return benchmark_simulator(  # type: ignore[no-any-return]
            "mujoco", self.variant, hand, self.perturb, perturbation_rng(seed), seed=seed
        )

    def trajectory(self, seed: int) -> Trajectory:
        """The goal trajectory of episode ``seed`` (the benchmark's)."""
        return variant_trajectory(self.variant, seed)
