"""Benchmark variants: the randomised world draws its cube per episode, reproducibly,
within its ranges, and the simulator of the episode has that cube."""

import numpy as np
import pytest

from handqp.bench.configs import VARIANTS
from handqp.errors import InvalidInput
from handqp.rrc import world

DR = VARIANTS["dr"]


def test_the_randomised_world_draws_each_episodes_cube_within_its_ranges():
    draws = np.array([DR.cube(seed) for seed in range(200)])
    mass, friction = draws[:, 0] / world.CUBE_MASS, draws[:, 1] / world.CUBE_FRICTION
    assert mass.min() >= 0.6 and mass.max() <= 1.6 and np.ptp(mass) > 0.9
    assert friction.min() >= 0.6 and friction.max() <= 1.4 and np.ptp(friction) > 0.7
    assert DR.cube(7) == DR.cube(7)  # reproducible from the seed
    assert DR.cube(7) != DR.cube(8)
    assert VARIANTS["nominal"].cube(7) == (world.CUBE_MASS, world.CUBE_FRICTION)
    assert DR.camera and not DR.official_scene


def test_the_episodes_simulator_has_the_drawn_cube():
    pytest.importorskip("mujoco")
    from handqp.sim.engine import benchmark_simulator

    mass, friction = DR.cube(3)
    sim = benchmark_simulator("mujoco", DR, DR.hand(), seed=3)
    assert sim.cube_mass == pytest.approx(mass)
    assert sim.cube_friction == pytest.approx(friction)
    assert sim.tip_cube_friction == pytest.approx(friction * world.TIP_FRICTION)
    assert sim.camera is not None  # the official camera protocol


def test_the_official_simulator_refuses_the_randomised_world():
    from handqp.sim.engine import benchmark_simulator

    with pytest.raises(InvalidInput, match="official world only"):
        benchmark_simulator("pybullet", DR, DR.hand(), seed=3)
