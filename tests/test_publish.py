"""The published pages are generated: docs/benchmarks.md, the README's headline
table and the generated blocks of docs/guides/gym.md equal what benchmarks/publish.py
renders from docs/results/."""

import importlib.util
import json
import re
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parent.parent / "benchmarks" / "publish.py"


def _publish():
    spec = importlib.util.spec_from_file_location("publish", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_published_pages_are_up_to_date():
    publish = _publish()
    entries = publish.load_manifest()
    assert entries, "docs/results/manifest.json lists no published run"
    assert publish.PAGE.read_text() == publish.render_page(entries)
    assert publish.README.read_text() == publish.render_readme(publish.README.read_text(), entries)


def test_every_published_table_names_its_environment():
    publish = _publish()
    for entry in publish.load_manifest():
        line = publish.provenance(publish._results(entry))
        assert "not recorded" not in line, line
        assert "mujoco" in line or "pybullet" in line, line


def test_the_gym_page_is_up_to_date():
    publish = _publish()
    page = publish.GYM_PAGE.read_text()
    assert page == publish.render_gym_page(page)
    for name in ("env speed table", "training summary"):
        start, end = publish._block(name)
        body = page.split(start, 1)[1].split(end, 1)[0]
        assert "Command: `python " in body and "packages:" in body, name


def _env_speed_ratios(step_size: int) -> dict[int, float]:
    """handqp's actions per second over the official environment's in the published
    run, for 1 and 2 environments at ``step_size``."""
    publish = _publish()
    results = json.loads(publish.ENV_SPEED.read_text())
    assert results["environment"]["packages"]["trifinger-simulation"] == "2.0.0"
    rows = {(r["env"], r["envs"], r["step_size"]): r for r in results["rows"]}
    ratios = {}
    for envs in (1, 2):
        handqp, official = rows["handqp", envs, step_size], rows["official", envs, step_size]
        ratios[envs] = handqp["actions_per_s"] / official["actions_per_s"]
        assert ratios[envs] == handqp["vs_official"]
    return ratios


@pytest.mark.parametrize("step_size", [1, 10])
def test_the_published_env_speed_run_shows_handqp_4x_the_official(step_size: int) -> None:
    """The issue's bar, at 1 and 10 control steps per action: handqp's environment
    (made with gymnasium.make) steps at least 4 times as fast as the official one, 1 and
    2 environments."""
    ratios = _env_speed_ratios(step_size)
    assert min(ratios.values()) >= 4, ratios


def test_the_docs_name_no_machine_specific_path():
    """No page, example or published result under docs/ (nor the README) names a
    folder of the machine that ran it."""
    root = SCRIPT.parent.parent
    pattern = re.compile(r"(/work/|/tmp/|/home/|/Users/|scratch/)")
    files = [root / "README.md", *sorted((root / "docs").rglob("*"))]
    found = [
        f"{path.relative_to(root)}: {match.group(0)}"
        for path in files
        if path.is_file() and path.suffix in (".md", ".json", ".py", ".yml")
        for match in [pattern.search(path.read_text())]
        if match
    ]
    assert found == []


def test_published_commands_hide_absolute_folders():
    """public_command replaces an absolute --out or --report folder by a placeholder and
    keeps relative ones and every other argument."""
    publish = _publish()
    assert (
        publish.public_command("handqp bench --report /srv/x/run --no-plots --seed 3")
        == "handqp bench --report DIR --no-plots --seed 3"
    )
    assert publish.public_command("handqp bench --out results --workers 2") == (
        "handqp bench --out results --workers 2"
    )
    assert publish.public_command("handqp bench --out ~/runs/a") == "handqp bench --out OUT"
