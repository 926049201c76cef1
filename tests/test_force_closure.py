"""The measured force closure: the cone check, the counters, the episode log and report."""

from __future__ import annotations

import math

import numpy as np
import pytest

from handqp.bench.aggregation import aggregate
from handqp.bench.report import markdown_table
from handqp.control.controller import make_controller
from handqp.control.force_closure import ForceClosure, closes_grasp, largest_force_error
from handqp.errors import InvalidInput
from handqp.rrc import sample_trajectory
from handqp.sim import Simulator, run_episode
from handqp.sim.episode import EpisodeLog

NORMALS = np.array([[1.0, 0.0, 0.0], [-0.5, np.sqrt(3) / 2, 0.0], [-0.5, -np.sqrt(3) / 2, 0.0]])


def tip_forces(normal: float, tangential: float) -> np.ndarray:
    """The force on each tip when it presses its face with ``normal`` [N] and pushes
    ``tangential`` [N] upward (the tip feels the opposite)."""
    on_cube = normal * NORMALS + tangential * np.array([0.0, 0.0, 1.0])
    return -on_cube


@pytest.mark.parametrize(
    ("normal", "tangential", "closed"),
    [
        (1.0, 0.0, True),
        (1.0, 0.49, True),  # inside mu = 0.5
        (1.0, 0.51, False),  # outside the cone
        (0.16, 0.0, True),  # above f_min / 2 = 0.15 N
        (0.14, 0.0, False),  # too light
        (-1.0, 0.0, False),  # pulling
    ],
)
def test_cone_check(normal, tangential, closed):
    assert closes_grasp(tip_forces(normal, tangential), NORMALS, 0.5, 0.15) is closed


def test_one_open_finger_opens_the_grasp():
    forces = tip_forces(1.0, 0.0)
    forces[2] = 0.0  # finger 2 lost its contact
    assert not closes_grasp(forces, NORMALS, 0.5, 0.15)


def test_counters_and_planned_force_error():
    meter = ForceClosure(friction=0.5, f_min=0.3)
    closed, slipping = tip_forces(1.0, 0.0), tip_forces(1.0, 0.8)
    meter.update(closed, NORMALS, held=False, planned=None)  # not held: not counted
    assert math.isnan(meter.last_closed) and meter.held_steps == 0
    meter.update(None, NORMALS, held=True)  # no force vector: not counted
    assert math.isnan(meter.last_closed) and meter.held_steps == 0
    plan = -closed + np.array([0.0, 0.0, 0.2])  # 0.2 N off on every finger
    meter.update(closed, NORMALS, held=True, planned=plan)
    assert meter.last_closed == 1.0 and math.isnan(meter.last_error)  # no plan before
    meter.update(slipping, NORMALS, held=True, planned=plan)
    assert meter.last_closed == 0.0
    # measured on the cube: -slipping = closed-on-cube + 0.8 z; the plan: + 0.2 z
    assert meter.last_error == pytest.approx(0.6)
    assert largest_force_error(slipping, plan) == pytest.approx(0.6)
    assert (meter.held_steps, meter.closed_steps) == (2, 1)
    summary = meter.summary()
    assert summary["force_closure_fraction"] == 0.5
    assert summary["force_closure_steps"] == 2
    assert summary["force_error_median"] == pytest.approx(0.6)
    meter.reset()
    assert meter.summary() == {
        "force_closure_fraction": None,
        "force_closure_steps": 0,
        "force_error_median": None,
        "force_error_p95": None,
    }


@pytest.mark.parametrize(("friction", "f_min"), [(0.0, 0.3), (np.nan, 0.3), (0.5, -1.0)])
def test_bad_settings_are_refused(friction, f_min):
    with pytest.raises(InvalidInput, match="friction > 0 and f_min >= 0"):
        ForceClosure(friction, f_min)


def test_qp_episode_logs_and_reports_its_measured_closure(pro):
    """A real MuJoCo episode of the QP with the chuck grasp: the log marks the held
    steps with force vectors, the episode info's fraction is theirs, and without a force
    vector (the official scalar sensor) nothing is counted."""
    trajectory = sample_trajectory(np.random.default_rng(0))
    controller = make_controller(pro, inner="qp", grasp="chuck")
    result = run_episode(Simulator(pro), controller, trajectory, steps=4000)
    closure = result.log.force_closure
    measured = np.isfinite(closure)
    assert measured.sum() > 1000  # the grasp closes within 4 s and is held
    assert set(np.unique(closure[measured]).tolist()) <= {0.0, 1.0}
    assert result.info["force_closure_steps"] == int(measured.sum())
    assert result.info["force_closure_fraction"] == pytest.approx(closure[measured].mean())
    assert result.info["force_closure_fraction"] > 0.2
    assert np.isnan(result.log.force_error).all()  # the fingertip QP plans no forces

    scalar = make_controller(pro, inner="qp", grasp="chuck")
    blind = run_episode(Simulator(pro, tip_sensor="scalar"), scalar, trajectory, steps=2500)
    assert np.isnan(blind.log.force_closure).all()
    assert blind.info["force_closure_fraction"] is None


def test_a_log_without_the_closure_arrays_loads_with_nan(tmp_path):
    log = EpisodeLog.allocate(5, 9, 3)
    for value in log.__dict__.values():
        value[...] = 1.0
    arrays = {k: v for k, v in log.__dict__.items() if k not in ("force_closure", "force_error")}
    path = tmp_path / "old.npz"
    np.savez_compressed(path, **arrays)
    loaded = EpisodeLog.load(path)
    assert np.isnan(loaded.force_closure).all() and loaded.force_closure.shape == (5,)
    assert np.isnan(loaded.force_error).all()
    np.testing.assert_array_equal(loaded.q, 1.0)


def test_report_weights_the_closure_by_held_steps():
    def episode(seed, fraction, steps, error=None):
        return {
            "variant": "nominal", "config": "wholehand-triangle", "seed": seed,
            "cumulative_reward": -1000.0, "drops": 0, "regrasps": 0, "time_to_first_goal_s": 2.0,
            "clipped_fraction": 0.0, "fallbacks": 0, "max_slack": 0.0,
            "joint_limit_excess_rad": 0.0, "torque_limit_excess_Nm": 0.0,
            "step_time_median_us": 50.0, "step_time_p99_us": 90.0, "real_time_factor": 2.0,
            "force_closure_fraction": fraction, "force_closure_steps": steps,
            "force_error_median": error, "force_error_p95": None if error is None else 2 * error,
        }  # fmt: skip

    table = aggregate([episode(0, 1.0, 3000, 0.2), episode(1, 0.5, 1000, 0.4)])
    row = table["nominal"]["wholehand-triangle"]
    assert row["force_closure_fraction"] == pytest.approx((3000 + 500) / 4000)
    assert row["force_error_median_N"] == pytest.approx(0.3)
    assert row["force_error_p95_N"] == pytest.approx(0.6)
    text = markdown_table(table)
    assert "| 87.5 | 0.30/0.60 |" in text
    unmeasured = aggregate([episode(0, None, 0)])["nominal"]["wholehand-triangle"]
    assert unmeasured["force_closure_fraction"] is None
    assert "| - | - |" in markdown_table({"nominal": {"x": unmeasured}})
