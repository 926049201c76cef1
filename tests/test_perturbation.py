"""Perturbation: sim-to-real effects inside the Simulator, and the bench's --perturb."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from handqp.bench.runner import run_benchmark
from handqp.errors import InvalidInput
from handqp.sim import Perturbation, Simulator

CLEAN = Perturbation(
    cube_delay_s=0.0,
    cube_position_std_m=0.0,
    cube_orientation_std_rad=0.0,
    cube_mass_range_kg=None,
    cube_friction_range=None,
    torque_noise_std_Nm=0.0,
    actuator_delay_steps=0,
)


@pytest.fixture(scope="module")
def sims(pro):
    return Simulator(pro), Simulator(pro, None, Perturbation(), np.random.default_rng(0))


def test_perturbation_needs_a_generator(pro):
    with pytest.raises(InvalidInput, match="default_rng"):
        Simulator(pro, None, Perturbation())
    with pytest.raises(InvalidInput, match="Perturbation"):
        Simulator(pro, None, "noise", np.random.default_rng(0))  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "fields",
    [
        {"cube_rate_hz": 0.0},
        {"cube_delay_s": -0.01},
        {"cube_position_std_m": float("nan")},
        {"torque_noise_std_Nm": float("inf")},
        {"cube_mass_range_kg": (0.2, 0.1)},
        {"cube_mass_range_kg": (0.0, 0.1)},
        {"cube_friction_range": (1.0,)},
        {"actuator_delay_steps": 1.5},
        {"actuator_delay_steps": -1},
    ],
)
def test_invalid_parameters_raise(fields):
    with pytest.raises(InvalidInput):
        Perturbation(**fields)


def test_cube_pose_is_held_at_10_hz_and_delayed(pro):
    delay = dataclasses.replace(CLEAN, cube_delay_s=0.02)
    sim = Simulator(pro, None, delay, np.random.default_rng(0))
    sim.reset(cube_position=[0.0, 0.0, 0.08])  # the cube falls: its pose changes
    true, seen = [], []
    for _ in range(250):
        obs = sim.step(np.zeros(pro.nv))
        true.append(sim.cube_pose()[0])
        seen.append(obs.cube_position)
    true, seen = np.array(true), np.array(seen)
    # updates at steps 100 and 200 (every 100 ms), held in between
    assert np.array_equal(seen[98], seen[0]) and not np.array_equal(seen[99], seen[98])
    assert np.array_equal(seen[99], seen[198])
    # the update at step 100 shows the true pose of step 80 (20 ms old)
    np.testing.assert_array_equal(seen[99], true[79])


def test_noise_mass_and_friction(pro, sims):
    _, sim = sims
    masses, frictions, errors = [], [], []
    for _ in range(5):
        obs = sim.reset()
        masses.append(sim.cube_mass)
        frictions.append(sim.cube_friction)
        errors.append(obs.cube_position - sim.cube_pose()[0])
        assert abs(np.linalg.norm(obs.cube_orientation) - 1.0) < 1e-12
    lo, hi = Perturbation().cube_mass_range_kg
    assert all(lo <= m <= hi for m in masses) and len(set(masses)) == 5
    assert all(0.7 <= f <= 1.0 for f in frictions) and len(set(frictions)) == 5
    errors = np.array(errors)
    assert 0 < np.abs(errors).max() < 0.01  # 1 mm std


def test_applied_torque_is_delayed_noisy_and_inside_the_limits(pro):
    p = Perturbation(torque_noise_std_Nm=0.05, actuator_delay_steps=2)
    sim = Simulator(pro, None, p, np.random.default_rng(1))
    sim.reset()
    command = pro.tau_max.copy()  # at the limit: noise must not push it beyond
    applied = [sim.step(command).tau for _ in range(6)]
    assert np.all(np.abs(applied[0]) <= 0.05 * 6) and np.all(np.abs(applied[1]) <= 0.05 * 6)
    for tau in applied:
        assert np.all(np.abs(tau) <= pro.tau_max)
    assert np.all(applied[2] <= pro.tau_max) and np.any(applied[2] < pro.tau_max)
    assert np.all(applied[2] > 0.5 * pro.tau_max)  # the delayed command has arrived


def test_no_noise_no_delay_equals_the_clean_simulator(pro, sims):
    clean, _ = sims
    quiet = Simulator(pro, None, CLEAN, np.random.default_rng(0))
    a, b = clean.reset(), quiet.reset()
    tau = np.full(pro.nv, 0.1)
    for k in range(120):
        a, b = clean.step(tau), quiet.step(tau)
        np.testing.assert_array_equal(a.q, b.q)
        np.testing.assert_array_equal(a.tau, b.tau)
        if k % 100 == 99:  # camera update step: the observed pose is the true one
            np.testing.assert_array_equal(a.cube_position, b.cube_position)


def test_bench_perturb_stores_a_separate_variant(tmp_path):
    episodes = run_benchmark(
        tmp_path, configs=("pinv-triangle",), episodes=1, steps=200, perturb=True
    )
    keys = sorted(str(e["variant"]) for e in episodes)
    assert keys == ["nominal", "nominal+perturb"]
    stored = json.loads(
        (tmp_path / "episodes" / "nominal+perturb" / "pinv-triangle" / "seed0.json").read_text()
    )
    assert stored["perturbed"] is True and "fallbacks" in stored
    again = run_benchmark(
        tmp_path / "again", configs=("pinv-triangle",), episodes=1, steps=200, perturb=True
    )
    assert [e["cumulative_reward"] for e in again] == [e["cumulative_reward"] for e in episodes]
