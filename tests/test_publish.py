"""The published pages are generated: docs/benchmarks.md and the README's headline
table equal what benchmarks/publish.py renders from docs/results/."""

import importlib.util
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
