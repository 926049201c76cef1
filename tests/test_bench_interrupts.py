"""The benchmark under interruption: SIGKILL, SIGINT, a second run, damaged files, a full disk.

``handqp bench`` runs as a real subprocess (two spawned workers) where a signal is
sent; the reference numbers come from an uninterrupted run in this process.
"""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from fs_faults import small_disk

from handqp.__main__ import main
from handqp.bench import runner
from handqp.bench.folder_lock import LOCK_NAME
from handqp.errors import OutputError

CONFIGS = "pinv-triangle,qp-triangle"
LONG = ["--episodes", "2", "--steps", "1500", "--configs", CONFIGS, "--no-plots"]
SHORT = ["--episodes", "1", "--steps", "200", "--configs", "pinv-triangle", "--no-plots"]


def rewards(out: Path) -> dict[tuple[str, int], float]:
    data = json.loads((out / "results.json").read_text())
    return {(e["config"], e["seed"]): e["cumulative_reward"] for e in data["episodes"]}


def episode_files(out: Path) -> list[Path]:
    return sorted(out.glob("episodes/*/*/seed*.json"))


def temporary_files(out: Path) -> list[Path]:
    return [p for p in out.rglob("*") if p.name.endswith(".tmp") or ".tmp." in p.name]


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> dict[tuple[str, int], float]:
    """Rewards of an uninterrupted run (in this process)."""
    out = tmp_path_factory.mktemp("reference")
    assert main(["bench", *LONG, "--workers", "1", "--out", str(out)]) == 0
    return rewards(out)


def default_sigint() -> None:
    """In the bench's process before it starts: Ctrl-C's default action. A process
    whose parent ignores SIGINT inherits that (a shell's background job does: ``pytest
    &`` in a script), and Python then installs no KeyboardInterrupt handler, so the
    signal these tests send would do nothing."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def start_bench(out: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "handqp", "bench", *LONG, "--workers", "2", "--out", str(out)]
        + list(extra),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=default_sigint,
    )


def wait_for(condition, timeout: float) -> bool:
    """Whether ``condition`` holds within ``timeout`` [s]. The bounds on a first episode
    file are generous (300 s): on a loaded machine a fresh subprocess and its spawned
    workers take over a minute to import and load the compiled code; the bound is not
    what these tests check."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(0.05)
    return False


def children(pid: int) -> list[int]:
    found = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout
    return [int(p) for p in found.split()]


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state != "Z"


def test_sigkill_leaves_no_worker_and_the_resume_equals_an_uninterrupted_run(tmp_path, reference):
    out = tmp_path / "b"
    bench = start_bench(out)
    try:
        assert wait_for(lambda: episode_files(out), 300), bench.stderr
        workers = children(bench.pid)
        assert len(workers) >= 2
        os.kill(bench.pid, signal.SIGKILL)
        bench.wait(5)
        assert wait_for(lambda: not any(alive(p) for p in workers), 5), [
            p for p in workers if alive(p)
        ]
    finally:
        bench.kill()
        bench.wait()
        bench.stdout.close()
        bench.stderr.close()
    finished = len(episode_files(out))
    assert 1 <= finished < 4
    assert main(["bench", *LONG, "--workers", "1", "--out", str(out)]) == 0
    assert rewards(out) == reference
    assert temporary_files(out) == []


def start_logged_bench(out: Path, *options: str) -> tuple[subprocess.Popen, Path]:
    """``handqp bench`` with ``options`` (two workers), its stdout and stderr written to
    files beside ``out`` (a pipe nobody reads could stall it); returns it and the
    stderr file."""
    out.parent.mkdir(parents=True, exist_ok=True)
    err = out.parent / "stderr.txt"
    with open(out.parent / "stdout.txt", "w") as stdout, open(err, "w") as stderr:
        bench = subprocess.Popen(
            [sys.executable, "-m", "handqp", "bench", *options, "--workers", "2", "--no-plots"]
            + ["--out", str(out)],
            stdout=stdout,
            stderr=stderr,
            preexec_fn=default_sigint,
        )
    return bench, err


def interrupt(bench: subprocess.Popen) -> tuple[float, list[int]]:
    """Send SIGINT; the time from the signal to the bench's exit [s], and the
    processes it had started that are still alive then."""
    started = children(bench.pid)
    signal_time = time.monotonic()
    bench.send_signal(signal.SIGINT)
    bench.wait(60)
    elapsed = time.monotonic() - signal_time
    return elapsed, [p for p in started if alive(p)]


def test_sigint_ends_120_000_step_episodes_within_2_s(tmp_path):
    """Ctrl-C while the workers run long episodes: exit 130 within 2 s of the signal,
    the running episodes discarded, no temporary file.

    The clock starts at the signal, once the bench has said on stderr that it runs the
    episodes, and the signal lands during the workers' start or their episodes alike:
    the bound holds for both, so when it lands does not matter."""
    out = tmp_path / "b"
    bench, err = start_logged_bench(
        out, "--episodes", "2", "--steps", "120000", "--configs", CONFIGS
    )
    try:
        assert wait_for(lambda: "running 4 episodes" in err.read_text(), 300), err.read_text()
        time.sleep(1.0)  # most often inside the episodes; the bound does not depend on it
        elapsed, left = interrupt(bench)
    finally:
        bench.kill()
        bench.wait()
    text = err.read_text()
    assert elapsed < 2.0, (elapsed, text)
    assert bench.returncode == 130, text
    assert "interrupted: 0 finished episodes are kept" in text
    assert "rerun the same command to resume" in text and "Traceback" not in text, text
    assert wait_for(lambda: not any(alive(p) for p in left), 2.0), left
    assert episode_files(out) == [] and temporary_files(out) == []


def test_sigint_keeps_the_finished_episodes(tmp_path):
    """Ctrl-C once an episode file is stored: exit 130 within 2 s, every file stored
    before the signal unchanged and readable, the running episodes discarded."""
    out = tmp_path / "b"
    bench, err = start_logged_bench(out, "--episodes", "8", "--steps", "1500", "--configs", CONFIGS)
    try:
        assert wait_for(lambda: episode_files(out), 300), err.read_text()
        kept = {p: p.read_text() for p in episode_files(out)}
        elapsed, left = interrupt(bench)
    finally:
        bench.kill()
        bench.wait()
    text = err.read_text()
    assert elapsed < 2.0, (elapsed, text)
    assert bench.returncode == 130, text
    assert "interrupted" in text and "Traceback" not in text, text
    assert wait_for(lambda: not any(alive(p) for p in left), 2.0), left
    assert all(p.read_text() == old for p, old in kept.items())
    stored = episode_files(out)
    assert set(kept) <= set(stored) and len(stored) < 16
    for path in stored:  # whole files only: the running episodes left nothing
        assert json.loads(path.read_text())["steps"] == 1500
    assert temporary_files(out) == []


def test_a_second_bench_on_the_same_folder_is_refused(tmp_path, capsys):
    out = tmp_path / "b"
    first = start_bench(out)
    try:
        assert wait_for(lambda: (out / LOCK_NAME).is_file() and children(first.pid), 30)
        assert wait_for(lambda: (out / LOCK_NAME).read_text().strip() == str(first.pid), 30)
        capsys.readouterr()
        assert main(["bench", *SHORT, "--workers", "1", "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert f"is in use by another handqp bench (pid {first.pid})" in err
    finally:
        first.kill()
        first.wait()
        first.stdout.close()
        first.stderr.close()
    # the lock dies with its owner: a third run goes ahead
    assert main(["bench", *SHORT, "--workers", "1", "--out", str(out)]) == 0


@pytest.mark.parametrize(
    "damage, reason",
    [
        (lambda text: text[: len(text) // 2], "is not valid JSON"),
        (lambda text: "[]", "holds a JSON list, expected an object"),
        (lambda text: text.replace('"drops"', '"dropz"'), "drops missing"),
        (
            lambda text: text.replace('"cumulative_reward": ', '"cumulative_reward": "x", "_": '),
            "cumulative_reward missing or not a number",
        ),
        (lambda text: text.replace("}", ', "seed": NaN}'), "is not valid JSON"),
    ],
)
def test_a_damaged_episode_file_is_named_moved_aside_and_rerun(tmp_path, capsys, damage, reason):
    out = tmp_path / "b"
    assert main(["bench", *SHORT, "--workers", "1", "--out", str(out)]) == 0
    before = rewards(out)
    (path,) = episode_files(out)
    good = path.read_text()
    path.write_text(damage(good))
    capsys.readouterr()
    assert main(["bench", *SHORT, "--workers", "1", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert str(path) in err and reason in err and "runs again" in err
    aside = path.with_name(path.name + ".damaged")
    assert aside.read_text() == damage(good)
    assert (
        json.loads(path.read_text())["cumulative_reward"] == json.loads(good)["cumulative_reward"]
    )
    assert rewards(out) == before


def test_results_are_strict_json(tmp_path):
    out = tmp_path / "b"
    assert main(["bench", *SHORT, "--workers", "1", "--out", str(out)]) == 0

    def refuse(token):
        raise ValueError(token)

    for path in [out / "results.json", *episode_files(out)]:
        data = json.loads(path.read_text(), parse_constant=refuse)
        assert data
    # no goal reached in 200 steps: the missing time is null, not NaN
    (episode,) = json.loads((out / "results.json").read_text())["episodes"]
    assert episode["time_to_first_goal_s"] is None


def test_a_full_disk_during_the_run_stops_it_with_nothing_half_written(
    tmp_path, capsys, monkeypatch
):
    """The episode write fails with ENOSPC (a tmpfs filled up after the checks, or a
    monkeypatched write where none can be mounted): one clear line, exit 2, no file
    under a final name and no temporary file."""
    with small_disk(tmp_path, "1m") as disk:
        folder = disk if disk is not None else tmp_path
        out = folder / "b"
        real = runner.write_episode

        def fill_then_write(path, metrics):
            if disk is not None:  # fill the disk to its last byte, then write for real
                try:
                    with (disk / "filler").open("wb") as f:
                        while True:
                            f.write(b"\0" * 4096)
                            f.flush()
                except OSError:
                    pass
                return real(path, metrics)
            raise OutputError(f"cannot write {str(path)!r}: {os.strerror(errno.ENOSPC)}")

        monkeypatch.setattr(runner, "write_episode", fill_then_write)
        capsys.readouterr()
        assert main(["bench", *SHORT, "--workers", "1", "--out", str(out)]) == 2
        lines = [line for line in capsys.readouterr().err.splitlines() if "error" in line]
        assert len(lines) == 1 and "No space left on device" in lines[0], lines
        assert episode_files(out) == []
        assert temporary_files(out) == []
        assert not (out / "results.json").exists()


def test_the_run_stops_at_the_first_failing_episode(tmp_path, capsys, monkeypatch):
    from handqp.errors import ControllerError

    real = runner.run_job
    ran = []

    def fail_second(job):
        ran.append(job)
        if len(ran) == 2:
            raise ControllerError("controller raised at step 7: boom", step=7)
        return real(job)

    monkeypatch.setattr(runner, "run_job", fail_second)
    out = tmp_path / "b"
    args = ["--episodes", "3", "--steps", "100", "--configs", "pinv-triangle", "--no-plots"]
    capsys.readouterr()
    assert main(["bench", *args, "--workers", "1", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "handqp bench: error: controller raised at step 7: boom" in err
    assert len(ran) == 2  # the third episode never started
    assert len(episode_files(out)) == 1 and temporary_files(out) == []


def test_temporary_files_of_a_killed_run_are_removed_by_the_next(tmp_path):
    out = tmp_path / "b"
    stale = out / "episodes" / "nominal" / "pinv-triangle" / ".seed0.json.k3x9.tmp"
    stale.parent.mkdir(parents=True)
    stale.write_text('{"config": "pinv')
    assert main(["bench", *SHORT, "--workers", "1", "--out", str(out)]) == 0
    assert not stale.exists() and temporary_files(out) == []
    assert len(episode_files(out)) == 1


def test_a_dead_worker_ends_the_run_in_one_line(tmp_path):
    """A worker killed from outside (say, by the out-of-memory killer)."""
    out = tmp_path / "b"
    bench = start_bench(out)
    try:

        def workers() -> list[int]:
            found = []
            for pid in children(bench.pid):
                try:
                    if b"spawn_main" in Path(f"/proc/{pid}/cmdline").read_bytes():
                        found.append(pid)
                except FileNotFoundError:
                    pass
            return found

        assert wait_for(lambda: len(workers()) == 2, 60)
        time.sleep(1.0)  # the workers have started their episodes
        os.kill(workers()[0], signal.SIGKILL)
        _, err = bench.communicate(timeout=30)
    finally:
        bench.kill()
        bench.wait()
    assert bench.returncode == 2
    lines = [line for line in err.splitlines() if "error" in line]
    assert len(lines) == 1 and "a worker process died" in lines[0], err
    assert "Traceback" not in err and temporary_files(out) == []
