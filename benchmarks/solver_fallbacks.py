"""Count the closed-loop QP solves that goldfarb-idnani fails, and check each with DAQP.

Runs benchmark episodes (a stress variant, nominal by default) with the QP controller
and, at every QP solve, checks the answer of handqp's Goldfarb-Idnani solver: a solve it
reports infeasible (the controller then falls back to the clipped closed form) is solved
again by DAQP (default settings, cold); if DAQP finds a solution the report was a false
infeasible. Solves both report optimal are compared too (largest |x - x_daqp|).

The solver runs behind a subclass of its backend, which sends the controller down its
general path (BlockQP assembly, then ``backend.solve``): the same QP and the same solver
as the compiled step (the tests check the two paths bit for bit), with a Python hook
around each solve. Every ``--sample``-th QP is kept and, after the episodes, solved by
both solvers from Python, interleaved, ``--repeats`` times each: the median solve time
of each and their ratio on the same QPs (goldfarb-idnani is a direct call of the
compiled ``solve_dense`` on a preallocated workspace, DAQP a call of ``daqp.solve``).

Usage::

    python benchmarks/solver_fallbacks.py [--config qp-triangle] [--variant nominal]
        [--seeds 0,1,2] [--steps 20000] [--sample 10] [--repeats 5]
"""

from __future__ import annotations

import argparse
import time
from collections import Counter

import numpy as np

from handqp.bench.configs import CONFIGS, VARIANTS, variant_trajectory
from handqp.control.controller import make_controller
from handqp.sim.episode import run_episode
from handqp.sim.scene import SceneConfig
from handqp.sim.simulator import Simulator
from handqp.solvers.backend import RawSolution
from handqp.solvers.goldfarb_idnani import GoldfarbIdnaniBackend, solve_dense, workspace
from handqp.solvers.qp_problem import QPProblem


def daqp_solve(problem: QPProblem) -> tuple[int, np.ndarray]:
    """DAQP at its default settings, cold: (exitflag, x)."""
    import daqp

    upper = np.concatenate([problem.ub, problem.h])
    lower = np.concatenate([problem.lb, np.full(problem.n_rows, -np.inf)])
    x, _, exitflag, _ = daqp.solve(problem.P, problem.q, problem.G, upper, lower)
    return exitflag, np.asarray(x, dtype=float)


class CheckedBackend(GoldfarbIdnaniBackend):
    """goldfarb-idnani, with every failed solve checked by DAQP."""

    counting = False  # not the constructor's warm-up solve

    def __init__(self, sample: int) -> None:
        super().__init__()
        self.sample = sample
        self.samples: list[QPProblem] = []
        self.solves = 0
        self.failures: Counter[str] = Counter()  # status -> solves
        self.false_infeasible = 0  # reported infeasible, solved by DAQP
        self.largest_difference = 0.0  # |x - x_daqp| over solves both solved
        self.counting = True

    def _solve(self, problem: QPProblem) -> RawSolution:
        raw = super()._solve(problem)
        if not self.counting:
            return raw
        self.solves += 1
        exitflag, x = daqp_solve(problem)
        if raw.solved:
            if exitflag == 1:
                difference = float(np.max(np.abs(raw.x - x)))
                self.largest_difference = max(self.largest_difference, difference)
        else:
            self.failures[raw.status] += 1
            self.false_infeasible += raw.status == "infeasible" and exitflag == 1
        if self.solves % self.sample == 0:
            self.samples.append(problem.copy())
        return raw


def episode(
    config: str, variant_name: str, seed: int, steps: int, sample: int
) -> tuple[CheckedBackend, int]:
    """One episode of ``config`` with the checked solver: (its backend, fallbacks)."""
    variant = VARIANTS[variant_name]
    hand = variant.hand()
    controller = make_controller(hand, **CONFIGS[config].controller_kwargs())
    backend = CheckedBackend(sample)
    controller.inner.backend = backend
    scene = SceneConfig(cube_mass=variant.cube_mass, cube_friction=variant.cube_friction)
    run_episode(Simulator(hand, scene), controller, variant_trajectory(variant, seed), steps)
    return backend, int(controller.stats.fallbacks)


def solve_times(problems: list[QPProblem], repeats: int) -> tuple[np.ndarray, np.ndarray]:
    """Median time [us] of each solver on each problem, the two interleaved."""
    ours = np.empty(len(problems))
    theirs = np.empty(len(problems))
    for i, problem in enumerate(problems):
        n, r = problem.n, problem.n_rows
        work, iwork = workspace(n, r)
        x = np.empty(n)
        arrays = (problem.P, problem.q, problem.G, problem.h, problem.lb, problem.ub)
        a, b = [], []
        for _ in range(repeats):
            start = time.perf_counter()
            solve_dense(*arrays, x, work, iwork)
            a.append(time.perf_counter() - start)
            start = time.perf_counter()
            daqp_solve(problem)
            b.append(time.perf_counter() - start)
        ours[i], theirs[i] = 1e6 * np.median(a), 1e6 * np.median(b)
    return ours, theirs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="qp-triangle", choices=sorted(CONFIGS))
    parser.add_argument("--variant", default="nominal", choices=sorted(VARIANTS))
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--sample", type=int, default=10, help="keep every n-th QP for timing")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    if CONFIGS[args.config].inner != "qp":
        parser.error(f"--config must be a QP configuration, got {args.config!r}")
    seeds = [int(s) for s in args.seeds.split(",")]
    print(f"{args.config}, {args.variant}, seeds {seeds}, {args.steps} steps each")
    print("seed  solves  failed (status: count)  false infeasible  fallbacks  max|x - x_daqp|")
    samples: list[QPProblem] = []
    totals = Counter()
    for seed in seeds:
        backend, fallbacks = episode(args.config, args.variant, seed, args.steps, args.sample)
        failed = ", ".join(f"{k}: {v}" for k, v in sorted(backend.failures.items())) or "-"
        print(
            f"{seed:4d}  {backend.solves:6d}  {failed:22s}  {backend.false_infeasible:16d}"
            f"  {fallbacks:9d}  {backend.largest_difference:.1e}"
        )
        totals.update(
            solves=backend.solves,
            failed=sum(backend.failures.values()),
            false_infeasible=backend.false_infeasible,
            fallbacks=fallbacks,
        )
        samples += backend.samples
    print(
        f"total: {totals['solves']} solves, {totals['failed']} failed, "
        f"{totals['false_infeasible']} false infeasible, {totals['fallbacks']} fallbacks"
    )
    if samples:
        ours, theirs = solve_times(samples, args.repeats)
        print(
            f"solve time on {len(samples)} of these QPs, median [us]: goldfarb-idnani "
            f"{np.median(ours):.2f}, daqp {np.median(theirs):.2f}, ratio daqp / goldfarb-idnani "
            f"{np.median(theirs / ours):.2f} (median of per-QP ratios)"
        )


if __name__ == "__main__":
    main()
