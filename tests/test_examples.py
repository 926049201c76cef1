"""Smoke tests of every example under docs/examples (the docs include them verbatim)."""

from __future__ import annotations

import dataclasses
import enum
import importlib.util
from pathlib import Path

import numpy as np
import pytest

from handqp.bench.configs import CONFIGS, VARIANTS
from handqp.control.controller import make_controller

EXAMPLES = Path(__file__).resolve().parent.parent / "docs" / "examples"


def load(name: str):
    spec = importlib.util.spec_from_file_location(f"example_{name}", EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_example_is_tested():
    names = {p.stem for p in EXAMPLES.glob("*.py")}
    assert names == {
        "qp_step",
        "pinv_vs_qp",
        "episode",
        "custom_task",
        "custom_hand",
        "wholehand",
        "wholehand_terms",
        "adaptive",
        "gym_env",
        "train_residual",
    }


def test_adaptive_learns_a_heavier_cubes_mass():
    out = load("adaptive").main(steps=4000, mass_factor=1.3)
    assert out["cube_mass"] == pytest.approx(1.3 * 0.094)
    # planned with the model's 94 g at the grasp; 3 s later within 5 % of the cube's
    assert abs(out["mass_estimate"] / out["cube_mass"] - 1) < 0.05
    # the planning friction within its floor and the probe's ceiling (2 x 0.5)
    assert np.isfinite(out["reward"]) and 0.15 <= out["friction_estimate"] <= 1.0


def test_qp_step():
    tau = load("qp_step").main(steps=3)
    assert tau.shape == (9,) and np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= 0.397)


def test_pinv_vs_qp_agree_without_active_constraint():
    assert load("pinv_vs_qp").main(steps=1) < 1e-8


def test_episode_short(tmp_path):
    log = tmp_path / "log.npz"
    reward = load("episode").main(steps=200, log=str(log))
    assert np.isfinite(reward) and reward < 0 and log.is_file()


def test_custom_task_scales_the_lower_joint_offsets_as_its_math_says():
    """w ||u_lower||^2 beside the joint-metric fingertip terms ||u - u*||^2: each lower
    joint's offset becomes u*_j / (1 + w), the others stay u*_j."""
    u_plain, u_effort = load("custom_task").main(steps=1)
    lower, other = [2, 5, 8], [0, 1, 3, 4, 6, 7]
    assert np.abs(u_plain[lower]).min() > 1e-4  # the task has something to scale
    np.testing.assert_allclose(u_effort[lower], u_plain[lower] / (1 + 1e-3), rtol=1e-8)
    np.testing.assert_allclose(u_effort[other], u_plain[other], rtol=1e-8, atol=1e-14)


def test_wholehand_terms_level_the_cube_and_cap_the_normal_force():
    """w ||alpha||^2 (w = 10) beside w_r ||alpha - alpha_ref||^2 (w_r = 0.1): alpha =
    w_r / (w_r + w) alpha_ref; finger 0 presses with the 1.5 N cap instead of the 2 N
    squeeze."""
    out = load("wholehand_terms").main(steps=1)
    alpha_ref = np.array([0.0, 0.0, 2.0])
    np.testing.assert_allclose(out["plain"]["angular_acceleration"], alpha_ref, atol=1e-3)
    np.testing.assert_allclose(
        out["terms"]["angular_acceleration"], 0.1 / 10.1 * alpha_ref, atol=1e-4
    )
    np.testing.assert_allclose(out["plain"]["normal"], 2.0, atol=1e-3)
    assert out["terms"]["normal"][0] == pytest.approx(1.5, abs=1e-9)
    assert np.all(out["terms"]["normal"][1:] > 1.5)


def test_custom_hand():
    tau = load("custom_hand").main(steps=5)
    assert tau.shape == (12,) and np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= 0.5)


def test_gym_env_zero_residual_is_the_benchmark_episode():
    """The page's example: the zero residual over 30 actions of 100 steps is the
    ``wholehand-triangle`` benchmark episode of seed 0."""
    pytest.importorskip("gymnasium")
    from handqp.bench.episode_job import EpisodeJob, run_job

    total = load("gym_env").main(max_steps=3000)
    expected = run_job(EpisodeJob("wholehand-triangle", "nominal", seed=0, steps=3000))
    assert total == pytest.approx(expected["cumulative_reward"], rel=1e-9)


def test_train_residual_short(tmp_path):
    """The training example, shortened: 16 actions of 250 steps (2 episodes of 2 000
    steps: the residual acts from the grasp at about step 1 500 on), its plot and its
    record. Needs the extra ``train``; CI installs it after the test command and runs
    this test again (.ci/run)."""
    pytest.importorskip("stable_baselines3")
    import json

    plot, record = tmp_path / "curve.png", tmp_path / "train.json"
    result = load("train_residual").main(
        timesteps=16,
        step_size=250,
        max_steps=2000,
        envs=1,
        eval_seeds=(1000,),
        plot=str(plot),
        json_path=str(record),
    )
    assert result["control_steps"] == 16 * 250
    assert len(result["curve"]) == 2  # two finished training episodes
    assert all(-2000 < r < 0 for r in result["curve"])  # a step's cost is below 1
    trained, zero = result["trained_returns"][0], result["zero_action_returns"][0]
    assert np.isfinite(trained) and np.isfinite(zero)
    # the policy's nonzero offsets reached the controller: another episode than zero's
    assert trained != zero
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert json.loads(record.read_text())["curve"] == result["curve"]


def settings(value: object, seen: frozenset = frozenset()) -> object:
    """Every setting reachable from ``value``, as plain data: the public attributes of
    handqp's objects (recursively; per-episode state such as ``stats`` and ``last_*``
    left out), dataclass fields, numbers, strings and arrays; other objects (Pinocchio's
    model, compiled functions) by their type."""
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, enum.Enum):
        return value.value
    if isinstance(value, np.ndarray):
        return (value.shape, value.ravel().tolist())
    if id(value) in seen:
        return "<cycle>"
    seen = seen | {id(value)}
    if isinstance(value, (list, tuple)):
        return [settings(v, seen) for v in value]
    if isinstance(value, dict):
        return {str(k): settings(v, seen) for k, v in sorted(value.items(), key=str)}
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        fields = dataclasses.fields(value)
        return {f.name: settings(getattr(value, f.name), seen) for f in fields}
    kind = type(value)
    if not kind.__module__.startswith("handqp") or isinstance(value, type):
        return kind.__qualname__
    public = {
        name: attribute
        for name, attribute in vars(value).items()
        if not name.startswith(("_", "last_")) and name != "stats"
    }
    return {"type": kind.__qualname__, **{k: settings(v, seen) for k, v in public.items()}}


def test_the_wholehand_guide_builds_the_benchmarked_controller():
    """The guide's snippet (docs/examples/wholehand.py) and the benchmark's
    wholehand-triangle in its nominal variant give controllers with equal settings,
    hand, outer loop and inner map alike; the comparison sees a changed option."""
    guide = load("wholehand").build()
    hand = VARIANTS["nominal"].hand()
    options = CONFIGS["wholehand-triangle"].controller_kwargs()
    benchmarked = make_controller(hand, **options)
    assert settings(guide) == settings(benchmarked)
    for change in ({"interpolation": "linear"}, {"joint_damping": 0.0}):
        other = make_controller(hand, **{**options, **change})
        assert settings(other) != settings(benchmarked), change


def test_readme_library_snippet_is_the_benchmarked_whole_hand_qp(capsys):
    """The README's library snippet runs (shortened) and builds the benchmark's
    wholehand-triangle configuration: its episode equals the configuration's."""
    readme = (EXAMPLES.parent.parent / "README.md").read_text()
    code = readme.split("## Library use", 1)[1].split("```python", 1)[1].split("```", 1)[0]
    assert "steps=10_000" in code
    namespace: dict[str, object] = {}
    exec(compile(code.replace("steps=10_000", "steps=800"), "README.md", "exec"), namespace)
    reward, drops = capsys.readouterr().out.split()
    from handqp.rrc import sample_trajectory
    from handqp.sim import Simulator, run_episode

    hand = namespace["hand"]
    reference = make_controller(hand, **CONFIGS["wholehand-triangle"].controller_kwargs())
    expected = run_episode(
        Simulator(hand), reference, sample_trajectory(np.random.default_rng(0)), steps=800
    )
    assert float(reward) == expected.summary.cumulative_reward and int(drops) == 0
