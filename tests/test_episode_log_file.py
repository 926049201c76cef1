"""Episode log files: validated on load, written atomically, with the applied torque."""

from __future__ import annotations

import io
import zipfile

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import handqp
from handqp.errors import InvalidLogFile, OutputError
from handqp.rrc.trajectory import Trajectory
from handqp.sim.episode import LOG_KEYS, EpisodeLog, run_episode
from handqp.sim.scene import SceneConfig
from handqp.sim.simulator import Simulator


def small_log(steps: int = 12) -> EpisodeLog:
    rng = np.random.default_rng(1)
    log = EpisodeLog.allocate(steps, 9, 3)
    for value in log.__dict__.values():
        value[:] = rng.normal(size=value.shape)
    return log


def _npz_bytes(arrays: dict[str, np.ndarray], compressed: bool) -> bytes:
    buffer = io.BytesIO()
    (np.savez_compressed if compressed else np.savez)(buffer, **arrays)
    return buffer.getvalue()


VALID = {c: _npz_bytes(dict(small_log().__dict__), c) for c in (False, True)}


def test_round_trip_is_exact(tmp_path):
    log = small_log()
    path = log.save(tmp_path / "run")
    assert path == tmp_path / "run.npz"
    loaded = EpisodeLog.load(path)
    for key in LOG_KEYS:
        np.testing.assert_array_equal(getattr(loaded, key), getattr(log, key))
    assert [p.name for p in tmp_path.iterdir()] == ["run.npz"]  # no temporary file left


def test_save_on_a_full_disk_leaves_nothing(tmp_path, monkeypatch):
    """A write that fails half-way (ENOSPC) leaves neither the file nor a temporary."""
    import errno

    import handqp.files

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(handqp.files.os, "fsync", full)
    with pytest.raises(OutputError, match="No space left on device"):
        small_log().save(tmp_path / "run.npz")
    assert list(tmp_path.iterdir()) == []


def test_the_log_records_the_applied_torque_beside_the_command(pro):
    """A controller commanding 1e6 N m: tau logs the command, tau_applied the clipped one."""

    class Huge:
        def reset(self, trajectory):
            pass

        def step(self, observation):
            return np.full(9, 1e6)

    trajectory = Trajectory(np.array([0]), np.array([[0.0, 0.0, 0.05]]))
    log = run_episode(Simulator(pro), Huge(), trajectory, steps=5).log
    np.testing.assert_array_equal(log.tau, 1e6)
    # the scene's motors clip at the smaller of the hand's limit and the official clip
    clip = np.minimum(pro.tau_max, SceneConfig().motor_torque_limit)
    np.testing.assert_allclose(log.tau_applied, clip[None, :].repeat(5, axis=0))


@pytest.mark.parametrize(
    "mutate, expected",
    [
        (lambda a: a.pop("tau_applied"), "missing tau_applied"),
        (lambda a: a.update(extra=np.zeros(3)), "unknown extra"),
        (lambda a: a.update(t=a["t"][:-1]), "steps = len(t) = 11"),
        (
            lambda a: a.update(tip_forces=a["tip_forces"][:, :, :2]),
            "tip_forces has shape (12, 3, 2)",
        ),
        (lambda a: a.update(q=a["q"].astype(complex)), "q has dtype complex128"),
        (lambda a: a.update(goal=np.array(["x"] * 12)), "goal has dtype <U1"),
        (lambda a: a.update(tau=a["tau"][:, :8]), "tau has shape (12, 8)"),
    ],
)
def test_wrong_keys_shapes_and_dtypes_are_named(tmp_path, mutate, expected):
    arrays = dict(small_log().__dict__)
    mutate(arrays)
    path = tmp_path / "log.npz"
    np.savez(path, **arrays)
    with pytest.raises(InvalidLogFile, match=expected.replace("(", r"\(").replace(")", r"\)")):
        EpisodeLog.load(path)


def test_a_header_claiming_more_data_than_the_file_holds(tmp_path):
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        for key, value in small_log().__dict__.items():
            member = io.BytesIO()
            np.lib.format.write_array(member, value)
            data = member.getvalue()
            if key == "q":  # claim 10**12 rows
                data = data.replace(b"(12, 9)", b"(1000000000000, 9)")
            archive.writestr(f"{key}.npy", data)
    path = tmp_path / "log.npz"
    path.write_bytes(buffer.getvalue())
    with pytest.raises(InvalidLogFile):
        EpisodeLog.load(path)


@settings(
    max_examples=150,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(
    compressed=st.booleans(),
    edits=st.lists(
        st.tuples(
            st.sampled_from(["flip", "truncate", "insert", "zero"]),
            st.floats(0, 1, exclude_max=True),
            st.integers(0, 255),
        ),
        min_size=1,
        max_size=4,
    ),
)
def test_mutated_files_load_or_raise_an_invalid_log_file(tmp_path_factory, compressed, edits):
    data = bytearray(VALID[compressed])
    for kind, where, byte in edits:
        k = int(where * len(data)) if data else 0
        if kind == "flip" and data:
            data[k] ^= byte or 1
        elif kind == "truncate":
            del data[k:]
        elif kind == "insert":
            data[k:k] = bytes([byte]) * 8
        elif kind == "zero" and data:
            data[k : k + 16] = bytes(len(data[k : k + 16]))
    path = tmp_path_factory.mktemp("mutated") / "log.npz"
    path.write_bytes(bytes(data))
    try:
        log = EpisodeLog.load(path)
    except handqp.HandQPError:
        return
    steps = len(log.t)
    nv = log.q.shape[1]
    assert log.tau_applied.shape == (steps, nv) and log.tip_forces.shape[0] == steps
    assert all(getattr(log, k).dtype == np.float64 for k in LOG_KEYS)


def test_an_episode_too_long_for_memory_is_refused_before_it_starts(pro):
    trajectory = Trajectory(np.array([0]), np.array([[0.0, 0.0, 0.05]]))
    with pytest.raises(handqp.errors.InvalidInput, match="steps=10000000000000: the episode log"):
        run_episode(Simulator(pro), None, trajectory, steps=10**13)
