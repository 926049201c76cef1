"""benchmarks/step_timing.py's episode rows, shortened: every configuration's episode
runs to its end, interleaved, with the reward run_job gives the same job."""

from __future__ import annotations

import importlib
from pathlib import Path

import numpy as np
import pytest

from handqp.bench.episode_job import EpisodeJob, run_job

BENCHMARKS = Path(__file__).resolve().parent.parent / "benchmarks"


def test_the_episode_rows_are_run_jobs_episodes(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.syspath_prepend(str(BENCHMARKS))
    step_timing = importlib.import_module("step_timing")
    steps = 60
    rows = step_timing.episode_costs(0, steps, 25, np.random.default_rng(0))
    assert tuple(rows) == step_timing.EPISODE_CONFIGS
    assert rows["pinv-chuck"]["ratio_to_pinv"] == 1.0
    for config, row in rows.items():
        assert row["us_per_step"] > 0
        job = EpisodeJob(config, "nominal", seed=0, steps=steps)
        assert row["cumulative_reward"] == run_job(job)["cumulative_reward"]
