"""Engine: build the simulator of an engine by name (``handqp bench --engine``).

``"mujoco"``: :class:`~handqp.sim.Simulator` (handqp's MuJoCo scene in the official
conditions); ``"pybullet"``: :class:`~handqp.sim.pybullet.PyBulletSimulator` (the
official RRC simulator, optional extra ``handqp[pybullet]``). Both step the same
controllers through the same :class:`~handqp.observation.Observation`.
"""

from __future__ import annotations

import numpy as np

from handqp.errors import InvalidInput
from handqp.hand_model import HandModel
from handqp.sim.camera import OFFICIAL_CAMERA, CameraProtocol
from handqp.sim.perturbation import Perturbation
from handqp.sim.scene import SceneConfig

__all__ = ["ENGINES", "benchmark_simulator", "make_simulator"]

ENGINES = ("mujoco", "pybullet")
"""Valid engine names."""


def make_simulator(
    engine: str,
    hand: HandModel,
    *,
    scene: SceneConfig | None = None,
    camera: CameraProtocol | None = None,
    tip_sensor: str = "vector",
    perturbation: Perturbation | None = None,
    rng: np.random.Generator | None = None,
):  # noqa: ANN201 (a Simulator or a PyBulletSimulator)
    """The simulator of ``engine`` for ``hand``.

    The MuJoCo options (scene, camera, tip sensor, perturbation) apply to
    ``"mujoco"``; the official simulator has its own fixed world, so ``"pybullet"``
    accepts only the defaults (None) for them and ``tip_sensor`` "vector" or "scalar"
    (it always observes the scalar sensor).

    Raises:
        InvalidInput: an unknown engine, or options the engine cannot honour.
        EngineNotAvailable: the engine's optional dependency is missing.
    """
    if engine == "mujoco":
        from handqp.sim.simulator import Simulator

        return Simulator(hand, scene, perturbation, rng, camera=camera, tip_sensor=tip_sensor)
    if engine == "pybullet":
        given = {
            "scene": scene,
            "camera": camera,
            "perturbation": perturbation,
        }
        unsupported = [name for name, value in given.items() if value is not None]
        if unsupported:
            raise InvalidInput(
                f"the pybullet engine runs the official world unchanged; it takes no "
                f"{', '.join(unsupported)} (use engine='mujoco' for other worlds)"
            )
        from handqp.sim.pybullet import PyBulletSimulator

        return PyBulletSimulator(hand)
    raise InvalidInput(f"unknown engine {engine!r}; valid: {', '.join(ENGINES)}")


def benchmark_simulator(
    engine: str,
    variant: object,
    hand: HandModel,
    perturb: bool = False,
    rng: np.random.Generator | None = None,
    seed: int = 0,
):  # noqa: ANN201 (a Simulator or a PyBulletSimulator)
    """The simulator of benchmark episode ``seed``: ``engine`` in the world of
    ``variant`` (a :class:`handqp.bench.configs.Variant`; its cube drawn for ``seed``
    where the variant randomises it), under the default perturbation (drawn from
    ``rng``) when ``perturb``.

    Raises:
        InvalidInput: the pybullet engine with a variant whose world is not the
            official one, or with ``perturb``.
    """
    name = getattr(variant, "name", variant)
    if engine == "pybullet":
        if perturb or not getattr(variant, "official_scene", False):
            raise InvalidInput(
                f"the pybullet engine runs the official world only: variant {name!r}"
                f"{' with --perturb' if perturb else ''} needs engine 'mujoco'"
            )
        return make_simulator("pybullet", hand)
    mass, friction = variant.cube(seed)  # type: ignore[attr-defined]
    scene = SceneConfig(cube_mass=mass, cube_friction=friction)
    if perturb:
        # the default perturbation, its mass and friction ranges around the variant's
        perturbation = Perturbation.around_cube(mass, friction)
        return make_simulator(engine, hand, scene=scene, perturbation=perturbation, rng=rng)
    camera = OFFICIAL_CAMERA if variant.camera else None  # type: ignore[attr-defined]
    return make_simulator(engine, hand, scene=scene, camera=camera)
