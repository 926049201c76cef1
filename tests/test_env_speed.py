"""benchmarks/env_speed.py, shortened: both environments step, every row is measured,
and the table it prints is the one the docs render from its JSON."""

from __future__ import annotations

import importlib
import json
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parent.parent / "benchmarks"


def test_env_speed_measures_both_environments_and_writes_the_docs_table(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("gymnasium")
    pytest.importorskip("trifinger_simulation")
    # the script's workers are spawned: they import it by name, from this folder
    monkeypatch.syspath_prepend(str(BENCHMARKS))
    env_speed = importlib.import_module("env_speed")
    publish = importlib.import_module("publish")
    results = env_speed.main(control_steps=40, step_sizes=(20,), repeats=1)
    rows = {(r["env"], r["envs"]): r for r in results["rows"]}
    assert set(rows) == {
        ("handqp", 1),
        ("official", 1),
        ("handqp", 2),
        ("official", 2),
        ("handqp SyncVectorEnv", 2),
        ("handqp AsyncVectorEnv", 2),
    }
    for row in rows.values():
        assert row["actions_per_s"] > 0 and row["step_size"] == 20
        assert row["control_steps_per_s"] == row["actions_per_s"] * 20
        assert row["actions_per_s"] == max(row["measured_actions_per_s"])
    assert rows["official", 2]["vs_official"] == 1.0
    (wrappers,) = results["wrappers"]
    assert wrappers["step_size"] == 20
    assert 0 < wrappers["step_us"] < float("inf")
    assert 0 < wrappers["wrappers_us"] < wrappers["step_us"]
    assert results["environment"]["packages"]["trifinger-simulation"] == "2.0.0"
    assert results["command"].endswith("--step-sizes 20 --repeats 1")
    printed = capsys.readouterr().out
    table = publish.env_speed_table(json.loads(json.dumps(results)))
    assert table in printed
