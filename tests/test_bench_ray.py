"""``handqp bench --executor ray``: the same episodes and files as the process pool.

Needs the ``ray`` extra (``pip install 'handqp[ray]'``); skipped without it. One local
Ray instance (2 CPUs) is started by the benchmark itself and shut down after it.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest

from handqp.__main__ import main

ray = pytest.importorskip("ray")
psutil = pytest.importorskip("psutil")

ARGS = [
    "--episodes",
    "2",
    "--steps",
    "300",
    "--configs",
    "pinv-triangle,qp-triangle",
    "--workers",
    "2",
    "--no-plots",
]


def ray_processes() -> set[int]:
    """Process ids of Ray's own processes (raylet, GCS, workers, dashboard) on this machine."""
    found = set()
    for process in psutil.process_iter(["pid", "name", "cmdline"]):
        try:
            text = " ".join([process.info["name"] or "", *(process.info["cmdline"] or [])])
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            continue
        if any(k in text for k in ("raylet", "gcs_server", "ray::", "ray/dashboard", "ray_client")):
            found.add(process.info["pid"])
    return found


def episodes(out: Path) -> dict[tuple[str, int], dict]:
    data = json.loads((out / "results.json").read_text())
    return {(e["config"], e["seed"]): e for e in data["episodes"]}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The same benchmark through the process pool and through a local Ray instance."""
    pool = tmp_path_factory.mktemp("pool")
    on_ray = tmp_path_factory.mktemp("ray")
    assert not ray.is_initialized()
    before = ray_processes()
    assert main(["bench", *ARGS, "--out", str(pool)]) == 0
    assert main(["bench", *ARGS, "--executor", "ray", "--out", str(on_ray)]) == 0
    assert not ray.is_initialized()
    end = time.monotonic() + 15
    while ray_processes() - before and time.monotonic() < end:
        time.sleep(0.2)
    return pool, on_ray, ray_processes() - before


def test_ray_gives_the_process_pools_rewards(runs):
    pool, on_ray, _ = runs
    by_pool, by_ray = episodes(pool), episodes(on_ray)
    assert sorted(by_ray) == [(c, s) for c in ("pinv-triangle", "qp-triangle") for s in (0, 1)]
    for key, episode in by_pool.items():
        assert by_ray[key]["cumulative_reward"] == episode["cumulative_reward"]
        assert by_ray[key]["drops"] == episode["drops"]
    # the same files: episode by episode, the stored metrics differ only in timings
    timing = {"real_time_factor", "step_time_median_us", "step_time_p99_us"}
    for path in sorted(pool.glob("episodes/*/*/seed*.json")):
        a = json.loads(path.read_text())
        b = json.loads((on_ray / path.relative_to(pool)).read_text())
        assert {k: v for k, v in a.items() if k not in timing} == {
            k: v for k, v in b.items() if k not in timing
        }


def test_ray_is_shut_down_and_leaves_no_process(runs):
    *_, left = runs
    assert left == set()


def test_a_sweep_moves_from_ray_to_the_process_pool_and_resumes(runs, capsys):
    _, on_ray, _ = runs
    stored = {p: p.read_text() for p in on_ray.glob("episodes/*/*/seed*.json")}
    three = ["--episodes", "3", "--steps", "300", "--configs", "pinv-triangle,qp-triangle"]
    assert main(["bench", *three, "--workers", "1", "--no-plots", "--out", str(on_ray)]) == 0
    assert all(p.read_text() == text for p, text in stored.items())  # resumed, not rerun
    assert len(episodes(on_ray)) == 6
