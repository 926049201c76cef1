"""The import graph of handqp: every module imports on its own, and no package cycles.

Each module is imported first in a fresh interpreter (an import cycle shows up only when
the module on the cycle is the first one imported). The package-level graph is read
from the sources: a package's modules may import from packages below it only, so that
``handqp.constraints`` and ``handqp.tasks`` never import ``handqp.solvers``, and only
``handqp.sim`` imports MuJoCo.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

import handqp

ROOT = Path(handqp.__file__).parent


def _modules() -> list[str]:
    names = []
    for path in sorted(ROOT.rglob("*.py")):
        parts = path.relative_to(ROOT.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        names.append(".".join(parts))
    return names


def _imports(path: Path) -> set[str]:
    """The handqp modules ``path`` imports at module level (not under TYPE_CHECKING nor
    inside a function)."""
    tree = ast.parse(path.read_text())
    found: set[str] = set()
    for node in tree.body:
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
        elif isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
    return {name for name in found if name.split(".")[0] in ("handqp", "mujoco")}


def _package(module: str) -> str:
    """The top-level part of handqp a module belongs to (``handqp.solvers``, ...; the
    modules directly under handqp are each their own part)."""
    parts = module.split(".")
    return ".".join(parts[:2])


FORK_EACH = """
import os, sys, traceback
# The third-party packages first (handqp is not imported): each child pays only for
# handqp's own modules.
for extra in ("numpy", "scipy.linalg", "scipy.optimize", "scipy.spatial", "numba",
              "pinocchio", "qpsolvers", "osqp", "proxsuite", "daqp", "mujoco",
              "matplotlib.pyplot", "tqdm", "imageio", "ray", "pybullet"):
    try:
        __import__(extra)
    except ImportError:
        pass
failed, running = [], {}
names = sys.argv[1:]
while names or running:
    while names and len(running) < 2:
        name = names.pop(0)
        pid = os.fork()
        if pid == 0:  # a fresh interpreter state as far as handqp is concerned
            code = 0
            try:
                __import__(name)
            except BaseException:
                last = traceback.format_exc().strip().splitlines()[-1]
                sys.stderr.write(name + ": " + last + "\\n")
                code = 1
            sys.stderr.flush()
            os._exit(code)
        running[pid] = name
    pid, status = os.wait()
    if status:
        failed.append(running[pid])
    del running[pid]
print(" ".join(failed))
"""
"""Imports each module named on the command line in a forked child of an interpreter
that has imported the third-party packages but no part of handqp."""


def test_every_module_imports_first_in_a_fresh_interpreter():
    names = _modules()
    result = subprocess.run(
        [sys.executable, "-c", FORK_EACH, *names], capture_output=True, text=True, timeout=600
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "", f"modules that fail when imported first:\n{result.stderr}"
    assert len(names) > 100


def test_no_package_level_import_cycle():
    graph: dict[str, set[str]] = {}
    for path in ROOT.rglob("*.py"):
        module = ".".join(path.relative_to(ROOT.parent).with_suffix("").parts)
        source = _package(module)
        for target in _imports(path):
            if target.startswith("handqp.") and _package(target) != source:
                graph.setdefault(source, set()).add(_package(target))
    # Depth-first search for a cycle among the packages.
    state: dict[str, int] = {}
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return path[path.index(nxt) :] + [nxt]
            if state.get(nxt) is None and (cycle := visit(nxt)):
                return cycle
        state[node] = 2
        path.pop()
        return None

    for node in sorted(graph):
        if state.get(node) is None and (cycle := visit(node)):
            pytest.fail(" -> ".join(cycle))
    assert "handqp.solvers" not in graph.get("handqp.constraints", set())
    assert "handqp.solvers" not in graph.get("handqp.tasks", set())


def test_only_handqp_sim_imports_mujoco():
    importers = [
        str(path.relative_to(ROOT.parent))
        for path in ROOT.rglob("*.py")
        if "mujoco" in _imports(path) and path.relative_to(ROOT).parts[0] != "sim"
    ]
    assert importers == []


def test_the_controllers_are_exported_at_the_top():
    """What a user builds a controller from is one import away (in a fresh interpreter,
    so the lazy exports are what resolves them)."""
    code = (
        "from handqp import HandController, QPInnerMap, WholeHandInnerMap, make_controller\n"
        "from handqp.control.controller import HandController as H, make_controller as m\n"
        "from handqp.control.qp_inner_map import QPInnerMap as Q\n"
        "from handqp.control.wholehand_inner_map import WholeHandInnerMap as W\n"
        "assert (HandController, make_controller, QPInnerMap, WholeHandInnerMap) == (H, m, Q, W)\n"
        "import handqp\n"
        "assert {'HandController', 'QPInnerMap', 'WholeHandInnerMap', 'make_controller'}"
        " <= set(handqp.__all__)\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
