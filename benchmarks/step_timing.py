"""Time one control step (kinematics + inner map): seed pseudo-inverse vs QP backends.

One step is ``hand.state(q, dq)`` (Pinocchio kinematics and dynamics; with the tips'
dJ dq for a map whose ``state_tip_bias`` is True, as the controller computes it)
followed by the inner map's ``torque(state, command)``; the garbage collector is off
while timing (as in ``timeit``). All controllers run interleaved on the same states in
one run (the machine is shared and noisy), in a new random order at each
step, so the ratios are side by side. The states follow a smooth closed-loop-like trajectory of the
TriFingerPro around its default pose, with seed-like Cartesian commands (a squeeze
``k_into n`` plus a PID-like term); the grasp is held on alternate segments, with
contact normals fixed per segment as the state machine would. After the run it counts
the machine's own hiccups (clock gaps over 100 us per second in a loop that only reads
the clock), which set a floor under any p99 of a step this short.

``wholehand`` is the whole-hand QP (:class:`WholeHandInnerMap`, the
``wholehand-triangle`` configuration's inner map): on the held steps it gets an
:class:`ObjectCommand` (the cube centred among the tips, at rest, asked for a small
acceleration and the default 1 N squeeze), elsewhere the fingertip command. It is left
out with ``--pair``. ``wholehand:user-terms`` is the same map with one task and one
constraint added through the public API, written in plain numpy as a user would
(:class:`LevelCubeTask`, w ||alpha||^2, and :class:`NormalForceLimit`, finger 0's normal
force at most 2 N): its cost against ``wholehand`` on the held steps is what a user's
terms cost the whole-hand step.

``qp:user-task`` is the default QP with one task added through the public API (a
``Task`` subclass in plain numpy, :class:`JointEffortTask`): its cost against the
default QP step is what a user's task costs. ``--json PATH`` writes every step's median
and p99 [us] and their ratios to the pseudo-inverse step (and, for ``qp:user-task``, to
the default QP step; for ``wholehand:user-terms``, to ``wholehand``), per grasp state.

Then, in the same run, the per-step cost of whole benchmark episodes (simulation, the
outer loop, the estimators and the inner map: the loop of
:class:`~handqp.sim.episode_stepper.EpisodeStepper`, as
:func:`~handqp.bench.episode_job.run_job` runs it) of the configurations ``pinv-chuck``,
``pinv-triangle-nointerp``, ``qp-chuck`` and ``wholehand-triangle``
(:data:`~handqp.bench.configs.CONFIGS`), in the nominal world, trajectory ``--seed``,
``--episode-steps`` control steps (enough for the grasp and the carry). Each
configuration first runs its episode once untimed (compiling what it uses); then the
timed episodes run interleaved, ``--episode-chunk`` steps of each in a new random order
per round, so that the machine's load falls on all alike. Reported per configuration:
wall time per control step [us] (the garbage collector on, as in an episode), its
ratio to ``pinv-chuck``'s, and the episode's cumulative reward (the same as
``run_job``'s for that job), in the JSON under ``episodes``. ``--episode-steps 0``
leaves the episodes out.

Usage::

    python benchmarks/step_timing.py [--steps 4000] [--seed 0] [--solvers daqp,osqp] [--pair]
        [--episode-steps 6000] [--episode-chunk 250] [--json PATH]
"""

from __future__ import annotations

import argparse
import gc
import json
import platform
import time

import numpy as np

import handqp
from handqp.bench.configs import CONFIGS, VARIANTS, variant_trajectory
from handqp.constraints import Constraint, LinearConstraint
from handqp.control.command import CartesianCommand
from handqp.control.controller import make_controller
from handqp.control.object_command import ObjectCommand
from handqp.control.pseudo_inverse import PseudoInverseInnerMap
from handqp.control.qp_inner_map import QPInnerMap
from handqp.control.wholehand_inner_map import WholeHandInnerMap
from handqp.rrc.world import JOINT_DAMPING
from handqp.sim.engine import benchmark_simulator
from handqp.sim.episode_stepper import EpisodeStepper
from handqp.solvers import available_backends
from handqp.solvers.proxsuite_backend import ProxsuiteBackend
from handqp.tasks import Task

DEFAULT = "goldfarb-idnani"  # QPInnerMap's default solver
EPISODE_CONFIGS = ("pinv-chuck", "pinv-triangle-nointerp", "qp-chuck", "wholehand-triangle")
"""The configurations whose episodes are timed; the first is the ratios' base."""


class JointEffortTask(Task):
    """w ||u[joints]||^2, written as a user would: numpy error and Jacobian."""

    def __init__(self, joints: list[int], weight: float = 1e-3) -> None:
        super().__init__(weight)
        self.joints = list(joints)

    def compute_error(self, state, command, contacts=None) -> np.ndarray:
        return np.zeros(len(self.joints))

    def compute_jacobian(self, state, command, contacts=None) -> np.ndarray:
        return np.eye(state.q.shape[0])[self.joints]


class LevelCubeTask(Task):
    """w ||alpha||^2 on the whole-hand QP's cube angular acceleration, written as a user
    would: numpy error and Jacobian over x."""

    def n_variables(self, state, step) -> int:
        return step.variables.n

    def compute_error(self, state, step, contacts=None) -> np.ndarray:
        return np.zeros(3)

    def compute_jacobian(self, state, step, contacts=None) -> np.ndarray:
        A = np.zeros((3, step.variables.n))
        A[:, step.variables.angular_acceleration] = np.eye(3)
        return A


class NormalForceLimit(Constraint):
    """n_i . f_i <= f_max [N] on one finger's planned normal force, in numpy."""

    def __init__(self, finger: int, f_max: float) -> None:
        super().__init__()
        self.finger, self.f_max = finger, f_max

    def compute(self, state, step, contacts=None) -> LinearConstraint:
        G = np.zeros((1, step.variables.n))
        G[0, step.variables.force(self.finger)] = step.contact_normals[self.finger]
        return LinearConstraint(G, np.array([self.f_max]))


def trajectory(
    hand: handqp.HandModel, steps: int, rng: np.random.Generator, max_error: float
) -> list:
    """(q, dq, command) per step: smooth joint motion, seed-like commands.

    The command is F_i = 0.18 n_i + 1.5 e with n the jointly normalised tip-to-centre
    vectors and e a random walk clipped at +-max_error [m] (the seed's cube error); it
    carries a measured contact torque (random while a grasp is held, zero otherwise).
    """
    dt = 1e-3
    phase = rng.uniform(0, 2 * np.pi, hand.nv)
    freq = rng.uniform(0.2, 0.8, hand.nv)  # [Hz]
    amp = 0.15  # [rad]
    error = np.zeros(3)
    segment = 1000
    cases = []
    normals = np.zeros((hand.n_fingers, 3))
    for k in range(steps):
        t = k * dt
        q = hand.q_default + amp * np.sin(2 * np.pi * freq * t + phase)
        dq = amp * 2 * np.pi * freq * np.cos(2 * np.pi * freq * t + phase)
        q = np.clip(q, hand.q_min, hand.q_max)
        tips = hand.tip_positions(q)
        centre = tips.mean(axis=0)
        grasp = (k // segment) % 2 == 1
        if k % segment == 0:
            normals = centre - tips
            normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        error = np.clip(error + rng.normal(0.0, 0.002, 3), -max_error, max_error)  # [m]
        joint_n = (centre - tips) / np.linalg.norm(centre - tips)  # jointly normalised
        forces = 0.18 * joint_n + 1.5 * error[None, :]
        command = CartesianCommand(
            forces=forces,
            phase="move" if grasp else "align",
            grasp_held=grasp,
            contact_points=tips,
            contact_normals=normals.copy(),
            cube_position=centre,
            # the measured joint torque of the contacts, as the simulator reports it
            contact_torque=rng.normal(0.0, 0.05, hand.nv) if grasp else np.zeros(hand.nv),
        )
        cases.append((q, dq, command))
    return cases


def object_command(command: CartesianCommand, rng: np.random.Generator) -> ObjectCommand:
    """The whole-hand command of a held step: the cube at the tips' centre, at rest,
    asked for an acceleration of up to 1 m/s^2 and a 1 N squeeze per finger."""
    tips = command.contact_points
    assert tips is not None
    return ObjectCommand(
        forces=command.forces,
        phase=command.phase,
        grasp_held=True,
        contact_points=tips,
        contact_normals=command.contact_normals,
        cube_position=command.cube_position,
        contact_torque=command.contact_torque,
        cube_rotation=np.eye(3),
        cube_velocity=np.zeros(3),
        cube_angular_velocity=np.zeros(3),
        acceleration=rng.uniform(-1.0, 1.0, 3) / np.sqrt(3),
        angular_acceleration=np.zeros(3),
        squeeze=1.0,
        tip_targets=tips,
    )


def clock_gaps(seconds: float = 1.0, threshold: float = 100e-6) -> float:
    """Gaps longer than ``threshold`` [s] per second in a loop that only reads the
    clock: the machine's own hiccups (preemption, interrupts, the hypervisor), which set
    a floor under any p99 of a step a few tens of microseconds long."""
    gaps = 0
    now = time.perf_counter()
    end = now + seconds
    while now < end:
        last = now
        now = time.perf_counter()
        gaps += now - last > threshold
    return gaps / seconds


def episode_parts(config: str, seed: int) -> tuple:
    """(simulator, controller, trajectory) of a benchmark episode of configuration
    ``config`` in the nominal world along trajectory ``seed``, set up as
    :func:`~handqp.bench.episode_job.run_job` sets it up (MuJoCo, no perturbation)."""
    variant = VARIANTS["nominal"]
    hand = variant.hand()
    sim = benchmark_simulator("mujoco", variant, hand, seed=seed)
    controller = make_controller(hand, **CONFIGS[config].controller_kwargs())  # type: ignore[arg-type]
    return sim, controller, variant_trajectory(variant, seed)


def episode_stepper(config: str, seed: int, steps: int) -> EpisodeStepper:
    """A new episode (:func:`episode_parts`), ``steps`` control steps long."""
    return EpisodeStepper(*episode_parts(config, seed), steps)


def episode_costs(
    seed: int, steps: int, chunk: int, rng: np.random.Generator
) -> dict[str, dict[str, float]]:
    """Per configuration of :data:`EPISODE_CONFIGS`: ``us_per_step`` (wall time of its
    episode's control steps, simulation included, per step [us]), ``ratio_to_pinv``
    (to the first configuration's) and ``cumulative_reward``; the episodes run
    interleaved, ``chunk`` steps of each in a new random order per round, after one
    untimed episode of each."""
    for config in EPISODE_CONFIGS:  # warm-up: compile what each configuration uses
        episode_stepper(config, seed, steps).run(steps)
    steppers = {config: episode_stepper(config, seed, steps) for config in EPISODE_CONFIGS}
    wall = dict.fromkeys(EPISODE_CONFIGS, 0.0)
    rewards = dict.fromkeys(EPISODE_CONFIGS, 0.0)
    gc.collect()
    for _ in range(0, steps, chunk):
        for config in rng.permutation(EPISODE_CONFIGS):
            stepper = steppers[config]
            start = time.perf_counter()
            stepper.run(chunk)
            wall[config] += time.perf_counter() - start
    for config, stepper in steppers.items():
        rewards[config] = float(np.sum(stepper.log.reward))  # as run_episode sums them
    base = wall[EPISODE_CONFIGS[0]]
    return {
        config: {
            "us_per_step": wall[config] / steps * 1e6,
            "ratio_to_pinv": wall[config] / base,
            "cumulative_reward": rewards[config],
        }
        for config in EPISODE_CONFIGS
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=4000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--error", type=float, default=0.05, help="max cube error in the command [m]"
    )
    parser.add_argument("--solvers", default=",".join(available_backends()))
    parser.add_argument(
        "--pair",
        action="store_true",
        help="only the pseudo-inverse and the default QP, alternating (no other map between)",
    )
    parser.add_argument(
        "--episode-steps",
        type=int,
        default=6000,
        help="control steps of each timed episode (0: no episodes)",
    )
    parser.add_argument(
        "--episode-chunk", type=int, default=250, help="steps of one episode between switches"
    )
    parser.add_argument("--json", default=None, help="write the table to this JSON file")
    args = parser.parse_args()
    if args.episode_steps < 0 or args.episode_chunk < 1:
        parser.error(
            f"--episode-steps must be >= 0 and --episode-chunk >= 1, got "
            f"{args.episode_steps} and {args.episode_chunk}"
        )
    hand = handqp.trifingerpro()
    rng = np.random.default_rng(args.seed)
    cases = trajectory(hand, args.steps, rng, args.error)
    maps: dict[str, object] = {"pinv": PseudoInverseInnerMap(hand)}
    solvers = [DEFAULT] if args.pair else [DEFAULT, *args.solvers.split(",")]
    for name in dict.fromkeys(solvers):
        maps[f"qp:{name}"] = QPInnerMap(hand, name)
    lower = [3 * i + 2 for i in range(hand.n_fingers)]
    maps["qp:user-task"] = QPInnerMap(hand, DEFAULT, tasks=[JointEffortTask(lower)])
    commands = {}  # per map, when it takes other commands than the cases'
    if not args.pair:
        maps["wholehand"] = WholeHandInnerMap(hand, joint_damping=JOINT_DAMPING)
        commands["wholehand"] = [object_command(c, rng) if c.grasp_held else c for _, _, c in cases]
        maps["wholehand:user-terms"] = WholeHandInnerMap(
            hand,
            joint_damping=JOINT_DAMPING,
            tasks=[LevelCubeTask(1.0)],
            constraints=[NormalForceLimit(0, 2.0)],
        )
        commands["wholehand:user-terms"] = commands["wholehand"]
        if "proxsuite" in args.solvers.split(","):
            maps["qp:proxsuite-warm"] = QPInnerMap(hand, ProxsuiteBackend(warm_start=True))
        # variants of the default QP (DEFAULT's solver)
        maps["qp:shortcut"] = QPInnerMap(hand, DEFAULT, closed_form_first=True)
        maps["qp:cartesian"] = QPInnerMap(hand, DEFAULT, metric="cartesian", n_faces=4)
        maps["qp:generic"] = QPInnerMap(hand, DEFAULT, block_structure=False)
    names = list(maps)
    tip_biases = {n: getattr(maps[n], "state_tip_bias", False) is True for n in names}
    times = {n: np.zeros(len(cases)) for n in names}
    taus = {n: np.zeros((len(cases), hand.nv)) for n in names}
    fallbacks = dict.fromkeys(names, 0)
    for k in (0, 1000, 1001) * 70:  # warm-up, on a held step too
        q, dq, command = cases[min(k, len(cases) - 1)]
        for n in names:
            own = commands.get(n)
            maps[n].torque(
                hand.state(q, dq, tip_bias=tip_biases[n]),
                command if own is None else own[min(k, len(cases) - 1)],
            )
    # like timeit: no garbage-collector pauses inside the timed calls
    gc.collect()
    gc.disable()
    # a new random order at every step: each map follows every other equally often (a
    # fixed cyclic order would always put the same map before it, and a step run after
    # a heavy one finds colder caches)
    orders = [list(order) for order in rng.permuted(np.tile(names, (len(cases), 1)), axis=1)]
    for k, (q, dq, command) in enumerate(cases):
        for n in orders[k]:
            inner = maps[n]
            own = commands.get(n)
            step_command = command if own is None else own[k]
            tip_bias = tip_biases[n]
            start = time.perf_counter()
            result = inner.torque(hand.state(q, dq, tip_bias=tip_bias), step_command)
            times[n][k] = time.perf_counter() - start
            taus[n][k] = result.tau
            fallbacks[n] += result.fallback
    gc.enable()
    episodes = (
        episode_costs(args.seed, args.episode_steps, args.episode_chunk, rng)
        if args.episode_steps
        else {}
    )
    noise = clock_gaps()
    grasp = np.array([c[2].grasp_held for c in cases])
    print(
        f"TriFingerPro, {len(cases)} steps, cube error <= {args.error} m, "
        "one step = hand.state + inner map [us]"
    )
    print(f"machine noise after the run: {noise:.0f} clock gaps > 100 us per second")
    table: dict[str, dict] = {}
    for label, mask in (("grasp off", ~grasp), ("grasp on", grasp), ("all", grasp | ~grasp)):
        if not mask.any():  # fewer than 1 000 steps hold no grasp
            continue
        base = np.median(times["pinv"][mask])
        qp_base = np.median(times[f"qp:{DEFAULT}"][mask])
        table[label] = {
            n: {
                "median_us": float(np.median(times[n][mask]) * 1e6),
                "p99_us": float(np.percentile(times[n][mask], 99) * 1e6),
                "ratio_to_pinv": float(np.median(times[n][mask]) / base),
                "ratio_to_default_qp": float(np.median(times[n][mask]) / qp_base),
                "fallbacks": int(fallbacks[n]),
            }
            for n in names
        }
        if "wholehand:user-terms" in times:
            ratio = np.median(times["wholehand:user-terms"][mask]) / np.median(
                times["wholehand"][mask]
            )
            table[label]["wholehand:user-terms"]["ratio_to_wholehand"] = float(ratio)
        print(f"\n{label} ({mask.sum()} steps)")
        print(
            f"{'map':24s} {'median':>8s} {'p99':>8s} {'ratio':>6s} {'fallb':>6s} {'|tau-def|':>10s}"
        )
        for n in names:
            t = times[n][mask] * 1e6
            diff = np.max(np.abs(taus[n][mask] - taus[f"qp:{DEFAULT}"][mask]))
            print(
                f"{n:24s} {np.median(t):8.1f} {np.percentile(t, 99):8.1f} "
                f"{np.median(t) / (base * 1e6):6.2f} {fallbacks[n]:6d} {diff:10.1e}"
            )
        if "wholehand:user-terms" in times:
            ratio = table[label]["wholehand:user-terms"]["ratio_to_wholehand"]
            print(f"wholehand:user-terms / wholehand: {ratio:.2f}")
    print()
    for n in names:
        inner = maps[n]
        if isinstance(inner, QPInnerMap):
            s = inner.stats
            print(
                f"{n:24s} steps {s['steps']}, QP solves {s['qp_solves']} "
                f"({100 * s['qp_solves'] / s['steps']:.0f}%), fallbacks {s['fallbacks']}, "
                f"final clips {s['final_clips']}"
            )
    clipped = np.mean(np.any(np.abs(taus["pinv"]) >= hand.tau_max - 1e-12, axis=1))
    print(f"pinv steps with a clipped joint: {100 * clipped:.0f}%")
    if episodes:
        print(
            f"\nepisodes (nominal, seed {args.seed}, {args.episode_steps} steps, simulation "
            f"included, interleaved in chunks of {args.episode_chunk} steps)"
        )
        print(f"{'config':24s} {'us/step':>8s} {'ratio':>6s} {'reward':>20s}")
        for config, row in episodes.items():
            print(
                f"{config:24s} {row['us_per_step']:8.1f} {row['ratio_to_pinv']:6.2f} "
                f"{row['cumulative_reward']:20.14g}"
            )
    if args.json:
        with open(args.json, "w") as file:
            json.dump(
                {
                    "command": "python benchmarks/step_timing.py "
                    + " ".join(
                        f"--{k.replace('_', '-')}" + ("" if v is True else f" {v}")
                        for k, v in vars(args).items()
                        if v not in (None, False)
                    ),
                    "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                    "python": platform.python_version(),
                    "steps": len(cases),
                    "clock_gaps_per_s": noise,
                    "maps": table,
                    "episode_steps": args.episode_steps,
                    "episodes": episodes,
                },
                file,
                indent=1,
            )
        print(f"written {args.json}")


if __name__ == "__main__":
    main()
