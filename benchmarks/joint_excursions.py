"""Replay benchmark episodes and explain every joint-limit excursion beyond 1e-3 rad.

For each step where a joint is more than ``--tolerance`` past a position limit, the
script compares three things over the excursion: the command on that joint (is it at
its torque limit, against the excursion?), the measured joint torque of the contacts
(``Observation.contact_torque``, acting during the step: does it push the joint
outward harder than the torque limit can push back?) and the contact force on the
finger's tip (zero while the cube presses on a link instead). An excursion with the
command saturated against it and an outward contact torque beyond the torque limit
is a load no torque-limited command holds.

Usage::

    python benchmarks/joint_excursions.py --config qp-triangle --seeds 21
    python benchmarks/joint_excursions.py --config qp-chuck --seeds 10,17
"""

from __future__ import annotations

import argparse

import numpy as np

from handqp.bench.configs import CONFIGS, VARIANTS, variant_trajectory
from handqp.control.controller import make_controller
from handqp.rrc.trajectory import EPISODE_LENGTH
from handqp.sim.simulator import Simulator


def replay(config: str, seed: int, steps: int) -> dict[str, np.ndarray]:
    """One benchmark episode (nominal variant), stepped here so the observation's
    contact torque is kept: q, the command and the contact torque acting in each step,
    and the tip-force magnitude of each finger after it."""
    variant = VARIANTS["nominal"]
    hand = variant.hand()
    sim = Simulator(hand)
    controller = make_controller(hand, **CONFIGS[config].controller_kwargs())
    trajectory = variant_trajectory(variant, seed)
    goals = trajectory.goals_for_steps(np.arange(steps))
    log = {
        "q": np.empty((steps, hand.nv)),
        "tau": np.empty((steps, hand.nv)),
        "contact_torque": np.empty((steps, hand.nv)),
        "tip_force": np.empty((steps, hand.n_fingers)),
    }
    observation = sim.reset()
    controller.reset(trajectory)
    for k in range(steps):
        if k == 0 or np.any(goals[k] != goals[k - 1]):
            sim.set_goal_marker(goals[k])
        tau = controller.step(observation)
        log["contact_torque"][k] = observation.contact_torque
        observation = sim.step(tau)
        log["q"][k] = observation.q
        log["tau"][k] = tau
        log["tip_force"][k] = np.linalg.norm(observation.tip_forces, axis=1)
    return log


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="qp-triangle", choices=sorted(CONFIGS))
    parser.add_argument("--seeds", default="21", help="comma-separated episode seeds")
    parser.add_argument("--steps", type=int, default=EPISODE_LENGTH)
    parser.add_argument("--tolerance", type=float, default=1e-3, help="[rad]")
    args = parser.parse_args()
    hand = VARIANTS["nominal"].hand()
    finger_of = np.empty(hand.nv, dtype=int)
    for i, joints in enumerate(hand.finger_joints):
        finger_of[joints] = i
    for seed in (int(s) for s in args.seeds.split(",")):
        log = replay(args.config, seed, args.steps)
        q = log["q"]
        excess = np.maximum(q - hand.q_max, hand.q_min - q)
        beyond = excess > args.tolerance
        print(
            f"{args.config} seed {seed}: worst excess {excess.max():.4f} rad, "
            f"{int(beyond.any(axis=1).sum())} steps beyond {args.tolerance:g} rad"
        )
        for j in np.flatnonzero(beyond.any(axis=0)):
            ks = np.flatnonzero(beyond[:, j])
            side = np.where(q[ks, j] > hand.q_max[j], 1.0, -1.0)  # +1: past q_max
            outward = side * log["contact_torque"][ks, j]
            saturated = -side * log["tau"][ks, j] >= hand.tau_max[j] - 1e-9
            print(
                f"  joint {j}: {ks.size} steps, t {ks[0] / 1000:.3f}-{ks[-1] / 1000:.3f} s; "
                f"command at its limit against the excursion on {100 * saturated.mean():.0f} %; "
                f"contact torque outward median {np.median(outward):.3f}, "
                f"min {outward.min():.3f} N m (torque limit {hand.tau_max[j]:.3f}); "
                f"tip force of finger {finger_of[j]} median "
                f"{np.median(log['tip_force'][ks, finger_of[j]]):.2f} N"
            )


if __name__ == "__main__":
    main()
