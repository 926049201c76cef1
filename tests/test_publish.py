"""The published pages are generated: docs/benchmarks.md and the README's headline
table equal what benchmarks/publish.py renders from docs/results/."""

import importlib.util
import re
from pathlib import Path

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
