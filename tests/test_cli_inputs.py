"""Every bad command-line input fails fast: one line, non-zero exit, nothing simulated.

Each case runs ``handqp ...`` in this process with the episode functions replaced by
ones that fail the test, so a case passes only if the command is refused before any
episode starts; it must also end within 5 s, print exactly one line on stderr (no
traceback) that names the option, and exit with status 2.
"""

from __future__ import annotations

import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fs_faults import read_only_folder, small_disk

import handqp.sim
from handqp.__main__ import main
from handqp.bench import arguments, runner
from handqp.sim.episode import EpisodeLog


def synthetic_log(steps: int = 20) -> EpisodeLog:
    rng = np.random.default_rng(0)
    log = EpisodeLog.allocate(steps, 9, 3)
    for value in log.__dict__.values():
        value[:] = rng.normal(size=value.shape) * 0.1
    log.t[:] = np.arange(1, steps + 1) * 1e-3
    log.cube_orientation[:] = [0, 0, 0, 1]
    return log


@pytest.fixture
def refused(monkeypatch, capsys):
    """Run ``main(argv)``; check that it is refused fast, in one line, before any episode."""

    def no_episode(*args, **kwargs):
        pytest.fail("an episode ran although the input is invalid")

    monkeypatch.setattr(handqp.sim, "run_episode", no_episode)
    monkeypatch.setattr(runner, "run_job", no_episode)

    def check(argv: list[str], *expected: str) -> str:
        capsys.readouterr()
        start = time.perf_counter()
        code = main(argv)
        elapsed = time.perf_counter() - start
        captured = capsys.readouterr()
        lines = [line for line in captured.err.splitlines() if line.strip()]
        assert code == 2, (code, captured.err)
        assert elapsed < 5.0
        assert len(lines) == 1, captured.err
        assert "Traceback" not in captured.err
        line = lines[0]
        assert line.startswith(f"handqp {argv[0]}: error: "), line
        for text in expected:
            assert text in line, line
        return line

    return check


BENCH = ["bench", "--episodes", "1", "--steps", "100", "--workers", "1", "--no-plots"]


# ---- handqp bench ------------------------------------------------------------------


def test_bench_out_is_a_file(refused, tmp_path):
    f = tmp_path / "F"
    f.write_text("x")
    refused([*BENCH, "--out", str(f)], "--out", "is a file, not a folder")


def test_bench_out_read_only(refused, tmp_path):
    with read_only_folder(tmp_path) as folder:
        refused([*BENCH, "--out", str(folder / "b")], "--out", str(folder))


def test_bench_out_on_a_full_disk(refused, tmp_path, monkeypatch):
    with small_disk(tmp_path) as disk:
        if disk is None:  # no tmpfs: report a full disk instead
            import shutil
            from collections import namedtuple

            usage = namedtuple("usage", "total used free")
            monkeypatch.setattr(shutil, "disk_usage", lambda path: usage(65536, 65536, 0))
            disk = tmp_path
        else:
            (disk / "filler").write_bytes(b"\0" * 40_000)
        line = refused([*BENCH, "--out", str(disk / "b")], "--out")
        assert "free" in line or "No space left" in line
        assert not list((disk / "b").rglob("*.json"))


@pytest.mark.parametrize(
    "option, value, expected",
    [
        ("--configs", "pinv-triangle,pinv-triangle", "'pinv-triangle' given more than once"),
        ("--variant", "nominal,nominal", "'nominal' given more than once"),
        ("--configs", "pinv-triangle,bogus", "unknown 'bogus'; valid: pinv-chuck"),
        ("--variant", "windy", "unknown 'windy'; valid: nominal"),
        ("--configs", "pinv-triangle,", "empty name"),
        ("--episodes", "0", "must be in 1..100000"),
        ("--steps", "0", "must be in 1..120000"),
        ("--steps", "10000000000000", "must be in 1..120000"),
        ("--seed", "-1", "must be in 0..4294967295"),
        ("--seed", "x", "expected an integer"),
        ("--workers", "0", "must be in 1..256"),
        ("--executor", "dask", "invalid choice: 'dask'"),
        ("--address", "auto", "needs --executor ray"),
    ],
)
def test_bench_bad_option(refused, tmp_path, option, value, expected):
    refused([*BENCH, "--out", str(tmp_path / "b"), option, value], option, expected)
    assert not (tmp_path / "b" / "episodes").exists()


def test_bench_ray_without_ray_installed(refused, tmp_path, monkeypatch):
    monkeypatch.setattr(arguments, "ray_available", lambda: False)
    refused(
        [*BENCH, "--out", str(tmp_path / "b"), "--executor", "ray"],
        "--executor ray needs Ray: pip install 'handqp[ray]'",
    )


def test_bench_report_of_a_folder_without_episodes(refused, tmp_path):
    refused(["bench", "--report", str(tmp_path)], "--report", "holds no benchmark episodes")


# ---- handqp run --------------------------------------------------------------------


@pytest.mark.parametrize(
    "option, value, expected",
    [
        ("--seed", "-1", "must be in 0..4294967295"),
        ("--steps", "10000000000000", "must be in 1..120000"),
        ("--steps", "0", "must be in 1..120000"),
        ("--controller", "mpc", "invalid choice: 'mpc'"),
        ("--trajectory", "/nonexistent/goals.json", "goals.json"),
    ],
)
def test_run_bad_option(refused, option, value, expected):
    refused(["run", option, value], option, expected)


def test_run_unknown_solver(refused):
    refused(
        ["run", "--controller", "qp", "--solver", "nope"], "--solver", "unknown QP solver 'nope'"
    )


def test_run_config_refused(refused):
    refused(["run", "--config", "nope"], "--config", "unknown configuration 'nope'", "pinv-chuck")
    refused(["run", "--config", "pinv-chuck", "--controller", "qp"], "--config", "give one")
    refused(["run", "--config", "pinv-chuck", "--solver", "daqp"], "--solver", "no QP")


def test_episode_commands_build_the_benchmark_configuration():
    """Without --controller an episode command builds a benchmark configuration (the
    whole-hand QP by default): its episode equals the benchmark configuration's, step
    for step; a configuration's parts are overridden by --grasp / --interpolation."""
    import argparse

    from handqp.bench.configs import CONFIGS
    from handqp.cli.arguments import DEFAULT_CONFIG, load_controller
    from handqp.control.controller import make_controller
    from handqp.rrc.trajectory import sample_trajectory

    hand = handqp.trifingerpro()
    trajectory = sample_trajectory(np.random.default_rng(0))

    def args(**given):
        keys = ("config", "controller", "grasp", "interpolation", "solver")
        return argparse.Namespace(**{k: given.get(k) for k in keys}, yaw_aware=False)

    def torques(controller):
        log = handqp.sim.run_episode(
            handqp.sim.Simulator(hand), controller, trajectory, steps=1500
        ).log
        return np.asarray(log.tau)

    assert DEFAULT_CONFIG == "wholehand-triangle"
    for given, name in (({}, DEFAULT_CONFIG), ({"config": "pinv-chuck"}, "pinv-chuck")):
        reference = make_controller(hand, **CONFIGS[name].controller_kwargs())
        np.testing.assert_array_equal(
            torques(load_controller(args(**given), hand)), torques(reference)
        )
    triangle = make_controller(
        hand, **{**CONFIGS["pinv-chuck"].controller_kwargs(), "grasp": "triangle"}
    )
    np.testing.assert_array_equal(
        torques(load_controller(args(config="pinv-chuck", grasp="triangle"), hand)),
        torques(triangle),
    )


def test_run_log_is_a_folder(refused, tmp_path):
    refused(["run", "--log", str(tmp_path)], "--log", "is a folder")
    refused(["run", "--log", "."], "--log", "is a folder")


def test_run_log_read_only(refused, tmp_path):
    with read_only_folder(tmp_path) as folder:
        refused(["run", "--log", str(folder / "x.npz")], "--log", str(folder))


def test_run_log_gets_npz_and_says_where(tmp_path, capsys, monkeypatch):
    target = tmp_path / "new" / "mylog"
    assert main(["run", "--steps", "20", "--log", str(target)]) == 0
    out = capsys.readouterr().out
    assert f"log written to {target}.npz" in out
    assert EpisodeLog.load(f"{target}.npz").q.shape == (20, 9)


# ---- handqp plot and render --from-log ---------------------------------------------


def _text_file(path: Path) -> None:
    path.write_text("not a log\n")


def _truncated(path: Path) -> None:
    synthetic_log().save(path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _missing_key(path: Path) -> None:
    arrays = dict(synthetic_log().__dict__)
    del arrays["tip_forces"]
    np.savez(path, **arrays)


def _ragged(path: Path) -> None:
    arrays = dict(synthetic_log().__dict__)
    arrays["q"] = arrays["q"][:-3]
    np.savez(path, **arrays)


def _wrong_shape(path: Path) -> None:
    arrays = dict(synthetic_log().__dict__)
    arrays["cube_orientation"] = arrays["cube_orientation"][:, :3]
    np.savez(path, **arrays)


def _strings(path: Path) -> None:
    arrays = dict(synthetic_log().__dict__)
    arrays["reward"] = np.array(["a"] * len(arrays["t"]))
    np.savez(path, **arrays)


def _single_array(path: Path) -> None:
    with path.open("wb") as f:
        np.save(f, np.zeros(3))


BAD_LOGS = {
    "text file": (_text_file, "is not a complete .npz archive"),
    "truncated": (_truncated, "is not a complete .npz archive"),
    "missing key": (_missing_key, "missing tip_forces"),
    "ragged": (_ragged, "q has shape (17, 9)"),
    "wrong shape": (_wrong_shape, "cube_orientation has shape (20, 3)"),
    "strings": (_strings, "reward has dtype <U1"),
    "single array": (_single_array, "is not a complete .npz archive"),
}


@pytest.mark.parametrize("kind", list(BAD_LOGS))
def test_plot_bad_log(refused, tmp_path, kind):
    make, expected = BAD_LOGS[kind]
    path = tmp_path / "log.npz"
    make(path)
    refused(["plot", str(path)], str(path), expected)
    assert not (tmp_path / "log.png").exists()


@pytest.mark.parametrize("kind", ["text file", "truncated", "ragged"])
def test_render_from_bad_log(refused, tmp_path, kind):
    make, expected = BAD_LOGS[kind]
    path = tmp_path / "log.npz"
    make(path)
    out = tmp_path / "v.gif"
    refused(["render", "--from-log", str(path), "--out", str(out)], str(path), expected)
    assert not out.exists()


def test_plot_missing_log(refused, tmp_path):
    refused(["plot", str(tmp_path / "none.npz")], "none.npz", "does not exist")


@pytest.mark.parametrize("bounds", ["a,b", "5,1", "nan,inf", "1", "-1,2", "1,2,3"])
def test_plot_bad_force_bounds(refused, tmp_path, bounds):
    path = tmp_path / "log.npz"
    synthetic_log().save(path)
    refused(["plot", str(path), f"--force-bounds={bounds}"], "--force-bounds", "0 <= f_min < f_max")


def test_plot_bad_out_suffix(refused, tmp_path):
    path = tmp_path / "log.npz"
    synthetic_log().save(path)
    refused(["plot", str(path), "--out", str(tmp_path / "x.txt")], "--out", ".png or .pdf or .svg")


# ---- handqp render -----------------------------------------------------------------


@pytest.mark.parametrize(
    "args, expected",
    [
        (["--width", "0"], "must be in 16..4096, got 0"),
        (["--width", "-5"], "must be in 16..4096, got -5"),
        (["--width", "100000", "--height", "100000"], "must be in 16..4096, got 100000"),
        (["--width", "63", "--height", "47"], "must be even for .mp4"),
        (["--fps", "0"], "--fps"),
        (["--fps", "nan"], "--fps"),
        (["--speed", "-1"], "--speed"),
        (["--distance", "0"], "--distance"),
        (["--elevation", "120"], "--elevation"),
        (["--steps", "0"], "--steps"),
    ],
)
def test_render_bad_option(refused, tmp_path, args, expected):
    out = tmp_path / "v.mp4"
    line = refused(["render", "--out", str(out), *args], expected)
    assert args[0] in line or "--width" in line
    assert not out.exists()


def test_render_bad_suffix(refused, tmp_path):
    refused(["render", "--out", str(tmp_path / "v.avi")], "--out", ".mp4 or .gif")


def test_render_out_read_only(refused, tmp_path):
    with read_only_folder(tmp_path) as folder:
        refused(["render", "--out", str(folder / "v.mp4")], "--out", str(folder))


def test_debug_shows_the_traceback(tmp_path):
    f = tmp_path / "F"
    f.write_text("x")
    with pytest.raises(handqp.HandQPError, match="is a file"):
        main([*BENCH, "--out", str(f), "--debug"])


def test_text_file_is_not_pickle(tmp_path):
    """np.load's pickle message never reaches the user: the archive check comes first."""
    path = tmp_path / "log.npz"
    _text_file(path)
    with pytest.raises(handqp.HandQPError) as info:
        EpisodeLog.load(path)
    assert "pickled" not in str(info.value)
    assert not zipfile.is_zipfile(path)
