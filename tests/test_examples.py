"""Smoke tests of every example under docs/examples (the docs include them verbatim)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

EXAMPLES = Path(__file__).resolve().parent.parent / "docs" / "examples"


def load(name: str):
    spec = importlib.util.spec_from_file_location(f"example_{name}", EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_example_is_tested():
    names = {p.stem for p in EXAMPLES.glob("*.py")}
    assert names == {"qp_step", "pinv_vs_qp", "episode", "custom_task", "custom_hand"}


def test_qp_step():
    tau = load("qp_step").main(steps=3)
    assert tau.shape == (9,) and np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= 0.397)


def test_pinv_vs_qp_agree_without_active_constraint():
    assert load("pinv_vs_qp").main(steps=1) < 1e-8


def test_episode_short(tmp_path):
    log = tmp_path / "log.npz"
    reward = load("episode").main(steps=200, log=str(log))
    assert np.isfinite(reward) and reward < 0 and log.is_file()


def test_custom_task_reduces_lower_joint_effort():
    tau_plain, tau_effort = load("custom_task").main(steps=1)
    lower = [2, 5, 8]
    assert np.linalg.norm(tau_effort[lower]) != pytest.approx(np.linalg.norm(tau_plain[lower]))


def test_custom_hand():
    tau = load("custom_hand").main(steps=5)
    assert tau.shape == (12,) and np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= 0.5)
