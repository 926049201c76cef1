"""How well the whole-hand controller's online estimates match MuJoCo's truth.

Runs ``wholehand-adaptive`` episodes in MuJoCo's official world (camera protocol) and
reports

- the tip-force estimate from proprioception (``controller.force_estimator``: the
  momentum observer through each finger's Jacobian) against MuJoCo's contact force on
  each fingertip, over the held steps in which every tip presses with at least
  0.3 N: median, p95 and max of |f_est - f_true| [N];
- the mass the carry plans with (``controller.outer.planning_mass``) 1 s after
  lift-off (the cube centre 5 mm above its resting height in a held grasp for the
  first time), for cubes of 0.7, 1 and 2 times the model's 94 g, as the relative error
  against the simulated mass.

    python benchmarks/estimation_accuracy.py [--seeds 10] [--steps 20000]
        [--mass-seeds 3] [--mass-steps 40000] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace

import numpy as np

import handqp
from handqp.bench.configs import CONFIGS, VARIANTS, variant_trajectory
from handqp.bench.episode_job import perturbation_rng
from handqp.rrc.world import CUBE_HALF_SIZE, CUBE_MASS
from handqp.sim.engine import benchmark_simulator

LIFT_HEIGHT = CUBE_HALF_SIZE + 0.005
"""Cube-centre height that counts as lifted [m]."""


def _episode(seed: int, steps: int, mass_factor: float = 1.0):  # noqa: ANN202
    """Run one episode; per step the force estimate, MuJoCo's tip forces, the planned
    mass, the true cube height and whether the grasp is held."""
    variant = replace(VARIANTS["nominal"], cube_mass=mass_factor * CUBE_MASS)
    hand = variant.hand()
    sim = benchmark_simulator("mujoco", variant, hand, False, perturbation_rng(seed), seed=seed)
    controller = handqp.make_controller(hand, **CONFIGS["wholehand-adaptive"].controller_kwargs())
    observation = sim.reset()
    controller.reset(variant_trajectory(variant, seed))
    estimator, outer = controller.force_estimator, controller.outer
    n = hand.n_fingers
    estimated = np.full((steps, n, 3), np.nan)
    true = np.full((steps, n, 3), np.nan)
    mass = np.full(steps, np.nan)
    height = np.full(steps, np.nan)
    held = np.zeros(steps, dtype=bool)
    for k in range(steps):
        observation = sim.step(controller.step(observation))
        if estimator is not None and estimator.forces is not None:
            estimated[k] = estimator.forces
        true[k] = observation.tip_forces
        command = controller.last_command
        held[k] = command is not None and command.grasp_held
        mass[k] = np.nan if outer.planning_mass is None else outer.planning_mass
        height[k] = sim.cube_pose()[0][2]
    return estimated, true, mass, height, held, sim.cube_mass


def force_accuracy(seeds: list[int], steps: int) -> dict[str, float]:
    """The tip-force estimate's error over the held, pressing steps of ``seeds``."""
    errors = []
    for seed in seeds:
        estimated, true, _, _, held, _ = _episode(seed, steps)
        pressing = held & (np.linalg.norm(true, axis=2).min(axis=1) > 0.3)
        pressing &= np.isfinite(estimated).all(axis=(1, 2))
        errors.append(np.linalg.norm(estimated - true, axis=2)[pressing].ravel())
    error = np.concatenate(errors)
    return {
        "episodes": len(seeds),
        "steps": steps,
        "samples": int(error.size),
        "median_N": float(np.median(error)),
        "p95_N": float(np.percentile(error, 95)),
        "max_N": float(np.max(error)),
    }


def mass_accuracy(seeds: list[int], steps: int, factors: tuple[float, ...]) -> list[dict]:
    """The planned mass 1 s after lift-off, for cubes of ``factors`` x the model's."""
    rows = []
    for factor in factors:
        for seed in seeds:
            _, _, mass, height, held, true_mass = _episode(seed, steps, factor)
            lifted = np.flatnonzero(held & (height > LIFT_HEIGHT))
            row = {"mass_factor": factor, "seed": seed, "true_mass_kg": true_mass}
            if lifted.size and lifted[0] + 1000 < steps:
                at = lifted[0] + 1000
                row.update(
                    lift_off_step=int(lifted[0]),
                    estimate_kg=float(mass[at]),
                    relative_error=float(mass[at] / true_mass - 1.0),
                )
            else:
                row.update(lift_off_step=None, estimate_kg=None, relative_error=None)
            rows.append(row)
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=10, help="episodes of the force check")
    parser.add_argument("--steps", type=int, default=20_000, help="steps per force episode")
    parser.add_argument("--mass-seeds", type=int, default=3, help="episodes per cube mass")
    parser.add_argument("--mass-steps", type=int, default=40_000, help="steps per mass episode")
    parser.add_argument("--json", help="write the figures to this file")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    forces = force_accuracy(list(range(args.seeds)), args.steps)
    print(
        f"tip forces, {forces['episodes']} episodes x {forces['steps']} steps, "
        f"{forces['samples']} tip samples: median {forces['median_N']:.4f} N, "
        f"p95 {forces['p95_N']:.4f} N, max {forces['max_N']:.3f} N"
    )
    masses = mass_accuracy(list(range(args.mass_seeds)), args.mass_steps, (0.7, 1.0, 2.0))
    print("| mass factor | seed | true [g] | lift-off step | estimate 1 s later [g] | error |")
    print("|---|---|---|---|---|---|")
    for row in masses:
        estimate = row["estimate_kg"]
        print(
            f"| {row['mass_factor']:g} | {row['seed']} | {1e3 * row['true_mass_kg']:.1f} | "
            f"{row['lift_off_step'] if row['lift_off_step'] is not None else 'no lift-off'} | "
            + (
                f"{1e3 * estimate:.1f} | {100 * row['relative_error']:+.1f} % |"
                if estimate is not None
                else "- | - |"
            )
        )
    print(f"({time.perf_counter() - start:.0f} s)")
    if args.json:
        with open(args.json, "w") as handle:
            json.dump({"forces": forces, "mass": masses}, handle, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
