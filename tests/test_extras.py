"""Dependencies by use: the core imports no simulator or plotting stack, and a command
whose extra is missing says which one to install."""

import subprocess
import sys

import pytest


def test_core_import_and_controller_load_no_simulator_or_plotting():
    code = (
        "import sys, handqp\n"
        "from handqp.control.controller import make_controller\n"
        "make_controller(handqp.trifingerpro(), inner='qp', grasp='triangle')\n"
        "print(sorted(m for m in ('mujoco', 'matplotlib', 'imageio', 'tqdm', 'pybullet', 'ray')"
        " if m in sys.modules))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]"


@pytest.mark.parametrize(
    ("missing", "argv", "extra"),
    [
        ("tqdm", ["bench", "--episodes", "1", "--steps", "10"], "bench"),
        ("mujoco", ["bench", "--episodes", "1", "--steps", "10"], "bench"),
        ("mujoco", ["run", "--steps", "10"], "sim"),
        ("imageio", ["render", "--steps", "10", "--out", "x.mp4"], "render"),
    ],
)
def test_a_missing_extra_is_named(tmp_path, missing, argv, extra):
    # in a fresh interpreter, a None entry in sys.modules makes ``import missing`` raise
    # ModuleNotFoundError, as if the extra that installs it were not installed
    code = (
        f"import sys; sys.modules[{missing!r}] = None\n"
        "from handqp.__main__ import main\n"
        f"sys.exit(main({argv!r}))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, timeout=60
    )
    assert done.returncode == 2
    err = done.stderr.strip()
    assert len(err.splitlines()) == 1, err
    assert f"pip install 'handqp[{extra}]'" in err
    assert not list(tmp_path.iterdir())
