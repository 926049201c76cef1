"""Where the whole-hand QP's held step and a whole-hand episode spend their time.

**Held step.** On the held steps of ``step_timing.py``'s trajectory (the same states and
object commands as its ``wholehand`` row), each part of the whole-hand inner map's
compiled path is timed on its own, in the order the map runs them, the map's own
methods and kernels called as it calls them: the state (``hand.state(q, dq,
tip_bias=True)``), the cached compiled settings, the plan's cube model and the cube's
inputs (``plan_model``, ``cube_inputs``), the variables' layout, the hand's inputs, the
compiled call (:func:`~handqp.solvers.wholehand_step.solve_wholehand`) and the plan's
blocks (:class:`~handqp.wholehand_variables.PlanBlocks`, its forces read as the
controller reads them); then the compiled call's own parts, each as a call of its own
on the same inputs (so each carries its own call overhead): the assembly
(:func:`~handqp.solvers.wholehand_step.assemble_wholehand`), the elimination
(:func:`~handqp.solvers.equality_qp.eliminate`) with its null space
(:func:`~handqp.linalg.null_space`) and the solve
(:func:`~handqp.solvers.goldfarb_idnani.solve_dense`); last, the whole
``torque(state, command)``. Each part runs over all held states in turn (its caches
warm), garbage collector off, three rounds; reported: the smallest round's median per
call [us].

**Episode.** One benchmark episode (nominal world, trajectory ``--seed``,
``--episode-steps`` control steps) of each of ``wholehand-triangle`` and
``pinv-chuck``, with a timer around each part of the control step (the simulator's
step, the hand state, the outer loop and its parts, the inner map, the force-closure
meter): wall time per control step [us], timers included, after one untimed episode.

Usage::

    python benchmarks/wholehand_profile.py [--steps 4000] [--seed 0] [--episode-steps 6000]
"""

from __future__ import annotations

import argparse
import gc
import time
from collections.abc import Callable

import numpy as np
from step_timing import episode_parts, object_command, trajectory

import handqp
from handqp.control.wholehand_inner_map import WholeHandInnerMap
from handqp.control.wholehand_inputs import cube_inputs
from handqp.linalg import null_space
from handqp.rrc.world import JOINT_DAMPING
from handqp.sim.episode_stepper import EpisodeStepper
from handqp.solvers.equality_qp import eliminate
from handqp.solvers.goldfarb_idnani import solve_dense, workspace_size
from handqp.solvers.wholehand_step import assemble_wholehand, solve_wholehand
from handqp.wholehand_variables import PlanBlocks


def median_us(calls: list[Callable[[], object]], rounds: int = 3) -> float:
    """The median wall time of the calls [us], each called once in turn, garbage
    collector off: the smallest median of ``rounds`` rounds, after one warm-up round
    (the machine is shared: a round that other processes slow down shows it)."""
    times = np.empty(len(calls))
    medians = []
    gc.collect()
    gc.disable()
    try:
        for call in calls:
            call()
        for _ in range(rounds):
            for k, call in enumerate(calls):
                start = time.perf_counter()
                call()
                times[k] = time.perf_counter() - start
            medians.append(np.median(times))
    finally:
        gc.enable()
    return float(min(medians) * 1e6)


def held_step_parts(steps: int, seed: int) -> list[tuple[str, float]]:
    """(part, median [us]) of the held step (see the module)."""
    hand = handqp.trifingerpro()
    rng = np.random.default_rng(seed)
    cases = trajectory(hand, steps, rng, 0.05)
    held = [(q, dq, object_command(c, rng)) for q, dq, c in cases if c.grasp_held]
    inner = WholeHandInnerMap(hand, joint_damping=JOINT_DAMPING)
    m = hand.n_fingers
    # each part's inputs, made by the parts before it (as the map makes them)
    states = [hand.state(q, dq, tip_bias=True) for q, dq, _ in held]
    commands = [command for _, _, command in held]
    settings = inner.compiled_settings()
    models = [inner.plan_model(c.cube_mass, c.friction) for c in commands]
    cubes = [cube_inputs(c, m, *model) for c, model in zip(commands, models, strict=True)]
    layouts = [inner._layout(cube.position, cube.acceleration_ref) for cube in cubes]
    hands = [inner.hand_inputs(s, s.tip_bias) for s in states]
    args = [
        (settings, v.offsets, tuple(h), tuple(c), np.empty(v.n), np.empty(hand.nv))
        for v, h, c in zip(layouts, hands, cubes, strict=True)
    ]
    assembled = [assemble_wholehand(*a[:4]) for a in args]
    reduced = [eliminate(*qp[1:]) for qp in assembled]
    used = [np.flatnonzero(np.any(qp[7] != 0.0, axis=0)) for qp in assembled]
    solves = []
    for P, q, G, h, lb, ub, *_ in reduced:
        floats, ints = workspace_size(q.shape[0], h.shape[0])
        work, iwork = np.empty(floats), np.empty(ints, dtype=np.int64)
        solves.append((P, q, G, h, lb, ub, np.empty(q.shape[0]), work, iwork))
    null_spaces = [
        (np.ascontiguousarray(qp[7][:, u]), qp[8]) for qp, u in zip(assembled, used, strict=True)
    ]
    tol, max_iter = inner.backend.tol, inner.backend.max_iter  # type: ignore[attr-defined]
    pairs = list(zip(states, commands, strict=True))
    parts: list[tuple[str, list[Callable[[], object]]]] = [
        (
            "hand.state(q, dq, tip_bias=True)",
            [lambda q=q, dq=dq: hand.state(q, dq, tip_bias=True) for q, dq, _ in held],
        ),
        ("compiled_settings (cached)", [inner.compiled_settings] * len(held)),
        (
            "plan_model + cube_inputs",
            [
                lambda c=c: cube_inputs(c, m, *inner.plan_model(c.cube_mass, c.friction))
                for c in commands
            ],
        ),
        ("_layout", [lambda c=c: inner._layout(c.position, c.acceleration_ref) for c in cubes]),
        ("hand_inputs", [lambda s=s: inner.hand_inputs(s, s.tip_bias) for s in states]),
        ("solve_wholehand (one compiled call)", [lambda a=a: solve_wholehand(*a) for a in args]),
        ("  assemble_wholehand", [lambda a=a: assemble_wholehand(*a[:4]) for a in args]),
        ("  eliminate", [lambda qp=qp: eliminate(*qp[1:]) for qp in assembled]),
        ("    null_space", [lambda A=A, b=b: null_space(A, b, 1e-10) for A, b in null_spaces]),
        ("  solve_dense", [lambda s=s: solve_dense(*s, tol, max_iter) for s in solves]),
        (
            "PlanBlocks (last_plan), forces read",
            [
                lambda v=v, a=a: PlanBlocks(v, a[4])["forces"]
                for v, a in zip(layouts, args, strict=True)
            ],
        ),
        ("torque(state, command), whole", [lambda s=s, c=c: inner.torque(s, c) for s, c in pairs]),
    ]
    return [(label, median_us(calls)) for label, calls in parts]


def episode_step_parts(config: str, seed: int, steps: int) -> tuple[float, dict[str, float]]:
    """(wall time per control step [us], {part: wall time per control step [us]}) of
    one episode of ``config`` with a timer around each part (see the module)."""
    EpisodeStepper(*episode_parts(config, seed), steps).run(steps)  # warm-up
    sim, controller, goals = episode_parts(config, seed)
    totals: dict[str, float] = {}

    def timed(owner: object, name: str, label: str) -> None:
        method = getattr(owner, name)
        totals[label] = 0.0

        def wrapper(*args: object, **kwargs: object) -> object:
            start = time.perf_counter()
            try:
                return method(*args, **kwargs)
            finally:
                totals[label] += time.perf_counter() - start

        setattr(owner, name, wrapper)

    outer = controller.outer
    timed(sim, "step", "simulator.step (physics, observation)")
    timed(controller, "step", "controller.step")
    timed(controller.hand, "state", "  hand.state")
    timed(outer, "command", "  outer loop (command)")
    timed(outer, "_read", "    inputs, state machine (_read)")
    timed(outer, "_cartesian", "    fingertip command (_cartesian)")
    for owner_name, name, label in (
        ("estimator", "update", "    cube estimator (update)"),
        (None, "_carry_command", "    carry command (_carry_command)"),
        ("carry", "advance", "      carry.advance"),
        ("carry", "accelerations", "      carry.accelerations"),
        ("carry", "tip_targets", "      carry.tip_targets"),
        ("slip_guard", "update", "      slip guard (update)"),
    ):
        owner = outer if owner_name is None else getattr(outer, owner_name, None)
        if owner is not None and hasattr(owner, name):
            timed(owner, name, label)
    timed(controller.inner, "torque", "  inner map (torque)")
    timed(controller.force_closure, "update", "  force-closure meter (update)")
    stepper = EpisodeStepper(sim, controller, goals, steps)
    gc.collect()
    start = time.perf_counter()
    stepper.run(steps)
    wall = time.perf_counter() - start
    return wall / steps * 1e6, {label: t / steps * 1e6 for label, t in totals.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=4000, help="trajectory steps (held step)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--episode-steps", type=int, default=6000)
    args = parser.parse_args()
    if args.steps < 2000 or args.episode_steps < 1:
        parser.error("--steps must be >= 2000 (the grasp holds from step 1000 to 1999)")
    print(f"held step: {args.steps}-step trajectory of step_timing.py, seed {args.seed}")
    print(f"{'part':40s} {'median us':>10s}")
    for label, us in held_step_parts(args.steps, args.seed):
        print(f"{label:40s} {us:10.1f}")
    for config in ("wholehand-triangle", "pinv-chuck"):
        per_step, parts = episode_step_parts(config, args.seed, args.episode_steps)
        print(
            f"\n{config} episode: nominal, seed {args.seed}, {args.episode_steps} steps, "
            f"{per_step:.1f} us per step (with the timers)"
        )
        print(f"{'part':40s} {'us/step':>10s}")
        for label, us in parts.items():
            print(f"{label:40s} {us:10.1f}")


if __name__ == "__main__":
    main()
