"""A shortened soak run: consecutive QP episodes raise nothing and keep torques finite
(the memory measurement itself is ``benchmarks/soak.py``)."""

from __future__ import annotations

import importlib.util
import io
from pathlib import Path


def test_short_soak():
    path = Path(__file__).resolve().parents[1] / "benchmarks" / "soak.py"
    spec = importlib.util.spec_from_file_location("soak", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    rows = module.soak(episodes=3, steps=300, out=io.StringIO())
    assert [r["episode"] for r in rows] == [0, 1, 2]
    assert all(r["rss_mb"] > 0 for r in rows)
