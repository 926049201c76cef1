"""The published numbers reproduce: rerun the short published benchmark episodes and
compare their rewards with the stored ones.

``docs/results/reproduce.json`` is the ``results.json`` of
``handqp bench --episodes 1 --steps 3000 --configs pinv-triangle,qp-triangle`` run with
the package versions of ``constraints.txt`` (it records them). With those versions the
rewards agree to the last bits; the tolerance only absorbs a different CPU's rounding
in numba's and MuJoCo's compiled code.
"""

import json
from pathlib import Path

import pytest

from handqp.bench.runner import EpisodeJob, run_job

PUBLISHED = Path(__file__).resolve().parent.parent / "docs" / "results" / "reproduce.json"
EPISODES = json.loads(PUBLISHED.read_text())["episodes"]


@pytest.mark.parametrize("episode", EPISODES, ids=lambda e: f"{e['config']}-seed{e['seed']}")
def test_a_published_episode_reproduces(episode):
    variant, _, engine = str(episode["variant"]).partition("@")
    job = EpisodeJob(
        episode["config"], variant, episode["seed"], episode["steps"], engine=engine or "mujoco"
    )
    rerun = run_job(job)
    assert rerun["cumulative_reward"] == pytest.approx(episode["cumulative_reward"], rel=1e-9)
    assert rerun["drops"] == episode["drops"]
