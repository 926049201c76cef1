"""Grasp and carry with every kind of tip force information, in both engines: force
vectors, the TriFingerPro's scalar sensor, zero forces and no sensor at all."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import handqp
from handqp.bench.configs import VARIANTS
from handqp.control.controller import make_controller
from handqp.errors import HandQPWarning
from handqp.rrc.trajectory import Trajectory
from handqp.sim import Simulator, run_episode
from handqp.sim.camera import OFFICIAL_CAMERA
from handqp.sim.pybullet import pybullet_available

needs_pybullet = pytest.mark.skipif(
    not pybullet_available(), reason="needs the official simulator: pip install 'handqp[pybullet]'"
)
LIFT = Trajectory(np.array([0]), np.array([[0.0, 0.0, 0.07]]))


class _Sensor:
    """A simulator whose observations carry only some of the tip force information."""

    def __init__(self, sim: object, keep: str) -> None:
        self.sim = sim
        self.keep = keep  # "scalar": the sensor only; "zero": zero vectors; "none"

    def __getattr__(self, name: str) -> object:
        return getattr(self.sim, name)

    def _filter(self, obs: handqp.Observation) -> handqp.Observation:
        m = obs.q.shape[0] // 3
        if self.keep == "scalar":
            assert obs.tip_force_sensor is not None
            return dataclasses.replace(obs, tip_forces=None, contact_torque=None)
        forces = np.zeros((m, 3)) if self.keep == "zero" else None
        return dataclasses.replace(
            obs, tip_forces=forces, contact_torque=None, tip_force_sensor=None
        )

    def reset(self, *args: object, **kwargs: object) -> handqp.Observation:
        return self._filter(self.sim.reset(*args, **kwargs))

    def step(self, tau: np.ndarray) -> handqp.Observation:
        return self._filter(self.sim.step(tau))


def _simulator(engine: str, hand: handqp.HandModel, sensor: str) -> object:
    if engine == "mujoco":
        native = {"vector": "vector", "scalar": "scalar", "none": "none", "zero": "vector"}
        sim = Simulator(hand, camera=OFFICIAL_CAMERA, tip_sensor=native[sensor])
        return _Sensor(sim, "zero") if sensor == "zero" else sim
    from handqp.sim.pybullet import PyBulletSimulator

    sim = PyBulletSimulator(hand)
    return sim if sensor == "scalar" else _Sensor(sim, sensor)


CASES = [
    pytest.param("mujoco", "vector", id="mujoco-vector"),
    pytest.param("mujoco", "scalar", id="mujoco-scalar"),
    pytest.param("mujoco", "zero", id="mujoco-zero"),
    pytest.param("mujoco", "none", id="mujoco-none"),
    pytest.param("pybullet", "scalar", marks=needs_pybullet, id="pybullet-scalar"),
    pytest.param("pybullet", "zero", marks=needs_pybullet, id="pybullet-zero"),
]


@pytest.mark.parametrize(("engine", "sensor"), CASES)
def test_grasps_and_lifts_the_cube(engine: str, sensor: str) -> None:
    hand = VARIANTS["nominal"].hand()
    sim = _simulator(engine, hand, sensor)
    controller = make_controller(hand, inner="pinv", grasp="triangle")
    blind = sensor in ("zero", "none")
    with pytest.warns(HandQPWarning, match="closed on tip position") if blind else _no_warning():
        result = run_episode(sim, controller, LIFT, steps=3000)
    machine = controller.outer.state_machine
    assert machine.grasps == 1 and machine.drops == 0
    assert machine.blind_closes == (1 if blind else 0)
    # carried: the cube's centre 3 cm or more above the table, near the goal
    z = result.log.cube_position[-200:, 2]
    assert np.all(z > 0.0325 + 0.03)
    assert np.linalg.norm(result.log.cube_position[-1] - LIFT.goals[0]) < 0.02


class _no_warning:
    def __enter__(self) -> None:
        import warnings

        self._catch = warnings.catch_warnings()
        self._catch.__enter__()
        warnings.simplefilter("error", HandQPWarning)

    def __exit__(self, *exc: object) -> None:
        self._catch.__exit__(*exc)
