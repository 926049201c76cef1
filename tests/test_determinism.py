"""Determinism: the same seed gives a bitwise-identical episode log."""

from __future__ import annotations

import numpy as np
import pytest

from handqp.control.controller import make_controller
from handqp.rrc.trajectory import sample_trajectory
from handqp.sim import Perturbation, Simulator, run_episode

STEPS = 500


def _log(hand, inner: str, perturbed: bool, seed: int):
    trajectory = sample_trajectory(np.random.default_rng(seed))
    if perturbed:
        # a faster camera than the default (50 Hz), so 500 steps see several updates
        sim = Simulator(hand, None, Perturbation(cube_rate_hz=50.0), np.random.default_rng(seed))
    else:
        sim = Simulator(hand)
    return run_episode(sim, make_controller(hand, inner=inner), trajectory, steps=STEPS).log


@pytest.mark.parametrize("perturbed", [False, True], ids=["clean", "perturbed"])
@pytest.mark.parametrize("inner", ["pinv", "qp"])
def test_same_seed_same_log(pro, inner, perturbed):
    a = _log(pro, inner, perturbed, seed=5)
    b = _log(pro, inner, perturbed, seed=5)
    for name, value in a.__dict__.items():
        assert np.array_equal(value, getattr(b, name), equal_nan=True), name


def test_perturbation_seed_changes_the_episode(pro):
    a = _log(pro, "pinv", True, seed=5)
    b = _log(pro, "pinv", True, seed=6)
    assert not np.array_equal(a.q, b.q)
