"""Steps per second of the MuJoCo scene with the three fingertips pressing on the cube.

Usage: python benchmarks/sim_speed.py [--steps N]

The fingers are first driven onto the cube faces (triangle positions) and squeeze it
with a constant torque; then, from that state, it times (a) bare ``mujoco.mj_step``
with the torque held and (b) ``Simulator.step`` (clipping, RRC damping, observation
with contact forces), interleaved, for the default scene (sphere tips, 5 no-slip
iterations), the same without the no-slip solver, and mesh fingertips. The
real-time factor is at 1 kHz (1 ms per step).
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np

import handqp
from handqp.control.pseudo_inverse import damped_pseudo_inverse_torque
from handqp.sim.scene import SceneConfig
from handqp.sim.simulator import Simulator


def press_on_cube(sim: Simulator, steps: int = 2500) -> np.ndarray:
    """Drive the tips onto the cube and squeeze; return the squeezing torque [N m]."""
    hand = sim.hand
    obs = sim.reset()
    centre = obs.cube_position
    angles = np.deg2rad([90.0, -30.0, 210.0])
    ring = np.stack([centre + [0.045 * np.cos(a), 0.045 * np.sin(a), 0.0] for a in angles])
    tau = np.zeros(hand.nv)
    for k in range(steps):
        state = hand.state(obs.q, obs.dq)
        if k < steps // 2:
            command = 2.0 * (ring - state.tip_positions)
        else:
            into = centre - state.tip_positions
            command = 0.3 * into / np.linalg.norm(into)
        tau = hand.clip_torque(
            state.h + damped_pseudo_inverse_torque(state.jacobian, command, 1e-6)
        )
        obs = sim.step(tau)
    return tau


def main(steps: int = 20_000) -> dict[str, float]:
    hand = handqp.trifingerpro()
    results: dict[str, float] = {}
    sims = {
        "sphere": Simulator(hand, SceneConfig()),
        "sphere no-slip off": Simulator(hand, SceneConfig(noslip_iterations=0)),
        "mesh": Simulator(hand, SceneConfig(tip_collision="mesh")),
    }
    held = {}
    for name, sim in sims.items():
        held[name] = press_on_cube(sim)
        forces = sim.observe().tip_forces
        print(f"[{name}] tips on the cube: |f| = {np.linalg.norm(forces, axis=1).round(2)} N")
    snapshots = {name: sim.data.qpos.copy() for name, sim in sims.items()}
    velocities = {name: sim.data.qvel.copy() for name, sim in sims.items()}
    timings: dict[str, list[float]] = {}
    chunk = 1000
    for _ in range(max(1, steps // chunk)):
        for name, sim in sims.items():
            m, d = sim.model, sim.data
            d.qpos[:] = snapshots[name]
            d.qvel[:] = velocities[name]
            d.ctrl[: hand.nv] = held[name]
            start = time.perf_counter()
            for _ in range(chunk):
                mujoco.mj_step(m, d)
            timings.setdefault(f"{name} mj_step", []).append(time.perf_counter() - start)
            d.qpos[:] = snapshots[name]
            d.qvel[:] = velocities[name]
            start = time.perf_counter()
            for _ in range(chunk):
                sim.step(held[name])
            timings.setdefault(f"{name} Simulator.step", []).append(time.perf_counter() - start)
    print(f"{'loop':36s} {'steps/s':>10s} {'x real time':>12s}")
    for key, chunks in timings.items():
        rate = chunk / float(np.median(chunks))
        results[key] = rate
        print(f"{key:36s} {rate:10.0f} {rate * 0.001:12.1f}")
    return results


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000)
    main(parser.parse_args().steps)
