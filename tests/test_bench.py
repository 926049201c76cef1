"""Benchmark metrics on synthetic logs, variants, and the CLI end to end."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from handqp.__main__ import main
from handqp.bench import (
    VARIANTS,
    aggregate,
    joint_limit_excess,
    reward_statistics,
    time_to_first_goal,
    torque_limit_excess,
    variant_trajectory,
)
from handqp.errors import InvalidInput
from handqp.rrc.trajectory import GOAL_RADIUS


def test_time_to_first_goal() -> None:
    t = 0.001 * np.arange(1, 11)
    goal = np.tile([0.1, 0.0, 0.05], (10, 1))
    goal[8:] = [0.0, 0.1, 0.05]  # the second goal starts at step 8
    cube = np.zeros((10, 3))
    cube[:, 2] = 0.05
    cube[5:, 0] = 0.085  # 1.5 cm from the first goal from step 5 on
    assert time_to_first_goal(t, cube, goal) == pytest.approx(0.006)
    assert math.isnan(time_to_first_goal(t, cube, goal, tolerance=0.01))
    cube[:, 0] = 0.0
    cube[9] = goal[0]  # reached only after the first goal ended: does not count
    assert math.isnan(time_to_first_goal(t, cube, goal))
    with pytest.raises(InvalidInput, match="must match"):
        time_to_first_goal(t, cube[:5], goal)


def test_limit_excess() -> None:
    q = np.array([[0.0, 1.0], [0.5, 1.7]])
    assert joint_limit_excess(q, np.array([-0.1, 0.0]), np.array([1.0, 1.57])) == pytest.approx(
        0.13
    )
    assert joint_limit_excess(q, np.array([-1.0, 0.0]), np.array([1.0, 2.0])) == 0.0
    tau = np.array([[0.1, -0.45], [0.39, 0.0]])
    assert torque_limit_excess(tau, np.full(2, 0.397)) == pytest.approx(0.053)
    assert torque_limit_excess(np.zeros((0, 2)), np.full(2, 0.397)) == 0.0


def test_reward_statistics_population_std() -> None:
    stats = reward_statistics([-1000.0, -3000.0, -2000.0, -6000.0])
    assert stats == {"mean": -3000.0, "median": -2500.0, "std": pytest.approx(1870.8287), "n": 4}


def test_aggregate_groups_and_sums() -> None:
    rows = [
        {
            "config": "a",
            "variant": "nominal",
            "seed": s,
            "cumulative_reward": r,
            "drops": d,
            "regrasps": 0,
            "time_to_first_goal_s": f,
            "clipped_fraction": 0.5,
            "fallbacks": 1,
            "max_slack": 0.0,
            "joint_limit_excess_rad": 0.0,
            "torque_limit_excess_Nm": 0.0,
            "step_time_median_us": 10.0,
            "step_time_p99_us": 20.0,
            "real_time_factor": 3.0,
        }
        for s, r, d, f in [(0, -100.0, 1, 2.0), (1, -300.0, 2, math.nan)]
    ]
    table = aggregate(rows)
    entry = table["nominal"]["a"]
    assert entry["reward"]["mean"] == -200.0  # type: ignore[index]
    assert entry["drops"] == 3 and entry["fallbacks"] == 2
    assert entry["first_goal_reached"] == 1 and entry["time_to_first_goal_s_median"] == 2.0


def test_paired_difference_by_hand() -> None:
    from handqp.bench.comparison import paired_difference

    d = paired_difference([-90.0, -110.0, -95.0, -80.0], [-100.0, -100.0, -100.0, -100.0])
    # differences 10, -10, 5, 20: mean 6.25, sample std 12.5, t(0.975, 3) = 3.1824
    assert d["n"] == 4 and d["better"] == 3 and d["worse"] == 1
    assert d["mean"] == pytest.approx(6.25)
    assert d["se"] == pytest.approx(6.25)
    assert d["ci_low"] == pytest.approx(6.25 - 3.182446305 * 6.25)
    assert d["ci_high"] == pytest.approx(6.25 + 3.182446305 * 6.25)
    assert math.isnan(paired_difference([1.0], [0.0])["se"])


def test_paired_comparisons_pair_seeds_with_the_matching_baseline() -> None:
    from handqp.bench.comparison import baseline_of, paired_comparisons

    assert baseline_of("qp-triangle") == "pinv-triangle"
    assert baseline_of("qp-chuck") == "pinv-chuck"
    assert baseline_of("qp-triangle-nograsp") == "pinv-triangle"
    assert baseline_of("wholehand-triangle") == "pinv-triangle-nointerp"
    assert baseline_of("pinv-triangle") is None

    def episode(config: str, seed: int, reward: float) -> dict[str, object]:
        return {"variant": "nominal", "config": config, "seed": seed, "cumulative_reward": reward}

    episodes = [
        episode("pinv-triangle", 0, -100.0),
        episode("pinv-triangle", 1, -300.0),
        episode("qp-triangle", 1, -250.0),
        episode("qp-triangle", 2, -1.0),  # no baseline episode: not paired
        episode("pinv-chuck", 0, -500.0),
        episode("qp-chuck", 0, -700.0),
    ]
    paired = paired_comparisons(episodes)["nominal"]
    assert paired["qp-triangle - pinv-triangle"]["n"] == 1
    assert paired["qp-triangle - pinv-triangle"]["mean"] == 50.0
    assert paired["qp-chuck - pinv-chuck"]["mean"] == -200.0
    assert paired["qp-chuck - pinv-chuck"]["worse"] == 1


def test_perimeter_variant_keeps_timing_and_moves_goals_out() -> None:
    nominal = variant_trajectory(VARIANTS["nominal"], 3)
    perimeter = variant_trajectory(VARIANTS["perimeter"], 3)
    np.testing.assert_array_equal(nominal.start_steps, perimeter.start_steps)
    np.testing.assert_array_equal(nominal.goals[:, 2], perimeter.goals[:, 2])
    radius = np.hypot(perimeter.goals[:, 0], perimeter.goals[:, 1])
    assert np.all(radius >= 0.75 * GOAL_RADIUS - 1e-12) and np.all(radius <= GOAL_RADIUS)


def test_cli_two_short_episodes_end_to_end(tmp_path, capsys) -> None:
    out = tmp_path / "bench"
    args = [
        "bench",
        "--episodes",
        "2",
        "--steps",
        "300",
        "--workers",
        "1",
        "--out",
        str(out),
        "--configs",
        "pinv-triangle,qp-triangle",
    ]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "| pinv-triangle |" in text and "| qp-triangle |" in text
    assert "seed paper: PyBullet sim" in text
    assert "| nominal | qp-triangle - pinv-triangle | 2 |" in text
    data = json.loads((out / "results.json").read_text())
    episodes = data["episodes"]
    assert [(e["config"], e["seed"]) for e in episodes] == [
        ("pinv-triangle", 0),
        ("qp-triangle", 0),
        ("pinv-triangle", 1),
        ("qp-triangle", 1),
    ]
    assert all(e["steps"] == 300 for e in episodes)
    assert data["summary"]["nominal"]["qp-triangle"]["torque_limit_excess_Nm"] == 0.0
    paired = data["paired"]["nominal"]["qp-triangle - pinv-triangle"]
    by_seed = {(e["config"], e["seed"]): e["cumulative_reward"] for e in episodes}
    differences = [by_seed["qp-triangle", s] - by_seed["pinv-triangle", s] for s in (0, 1)]
    assert paired["mean"] == pytest.approx(np.mean(differences))
    assert (out / "plots" / "reward_nominal.png").stat().st_size > 1000
    assert (out / "plots" / "episode_nominal.png").stat().st_size > 1000
    # Same seed, same numbers; and the rerun resumes from the stored episodes.
    stored = (out / "episodes" / "nominal" / "pinv-triangle" / "seed1.json").read_text()
    assert main(args) == 0
    again = json.loads((out / "results.json").read_text())["episodes"]
    assert [e["cumulative_reward"] for e in again] == [e["cumulative_reward"] for e in episodes]
    assert (out / "episodes" / "nominal" / "pinv-triangle" / "seed1.json").read_text() == stored
    assert main([*args, "--no-resume", "--no-plots"]) == 0
    fresh = json.loads((out / "results.json").read_text())["episodes"]
    assert [e["cumulative_reward"] for e in fresh] == [e["cumulative_reward"] for e in episodes]


def test_report_aggregates_the_stored_episodes_without_running(tmp_path, capsys, monkeypatch):
    from handqp.bench import runner

    out = tmp_path / "bench"
    base = ["--steps", "200", "--workers", "1", "--no-plots", "--configs", "pinv-triangle"]
    assert main(["bench", "--episodes", "2", *base, "--out", str(out)]) == 0
    first = json.loads((out / "results.json").read_text())
    # a second sweep into the same folder with other seeds, then a damaged file
    assert main(["bench", "--episodes", "1", "--seed", "5", *base, "--out", str(out)]) == 0
    damaged = out / "episodes" / "nominal" / "pinv-triangle" / "seed1.json"
    damaged.write_text("{")
    (out / "results.json").unlink()

    def no_episode(*args, **kwargs):
        pytest.fail("--report ran an episode")

    monkeypatch.setattr(runner, "run_job", no_episode)
    capsys.readouterr()
    assert main(["bench", "--report", str(out), "--no-plots"]) == 0
    err = capsys.readouterr().err
    assert str(damaged) in err and "skipped" in err
    data = json.loads((out / "results.json").read_text())
    assert [e["seed"] for e in data["episodes"]] == [0, 5]
    stats = data["summary"]["nominal"]["pinv-triangle"]
    assert stats["seeds"] == [0, 5] and stats["reward"]["n"] == 2
    assert data["episodes"][0] == first["episodes"][0]
    assert damaged.read_text() == "{"  # named, not moved: a report changes no episode
