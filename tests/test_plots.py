"""Episode-log plots: ``handqp plot LOG`` writes a PNG from a saved log."""

from __future__ import annotations

import numpy as np
import pytest

import handqp
from handqp.__main__ import main
from handqp.plots import plot_episode, write_episode_plot
from handqp.sim.episode import EpisodeLog


def synthetic_log(steps: int = 50) -> EpisodeLog:
    rng = np.random.default_rng(0)
    log = EpisodeLog.allocate(steps, 9, 3)
    log.t[:] = np.arange(1, steps + 1) * 1e-3
    for name in ("q", "dq", "tau", "cube_position", "tip_forces"):
        getattr(log, name)[:] = rng.normal(size=getattr(log, name).shape) * 0.1
    log.cube_orientation[:] = [0, 0, 0, 1]
    log.goal[:] = [0.05, 0.0, 0.06]
    log.goal[steps // 2 :] = [-0.05, 0.02, 0.07]
    log.reward[:] = -rng.uniform(0, 0.2, steps)
    return log


def test_plot_episode_panels():
    import matplotlib.pyplot as plt

    log = synthetic_log()
    log.force_closure[10:30] = 1.0  # 20 held steps with force vectors, 5 of them open
    log.force_closure[25:30] = 0.0
    log.force_error[11:30] = 0.5
    fig = plot_episode(log, tau_max=0.397, force_bounds=(0.3, 5.0))
    titles = [ax.get_title() for ax in fig.axes]
    assert "measured force closure (75% of 20 held steps)" in titles
    assert any(ax.get_ylabel() == "max_i |f_i - f_i plan| [N]" for ax in fig.axes)
    assert {"fingertip contact forces", "cube path (top view)", "joint speed"} <= set(titles)
    plt.close(fig)
    fig = plot_episode(synthetic_log())  # a log with no held step
    assert "measured force closure (no held step with force vectors)" in [
        ax.get_title() for ax in fig.axes
    ]
    plt.close(fig)


def test_the_estimates_panel_draws_the_planned_and_the_true_cube():
    import matplotlib.pyplot as plt

    log = synthetic_log()
    log.mass_estimate[20:] = np.linspace(0.094, 0.120, 30)
    log.cube_mass[:] = 0.120
    log.friction_estimate[20:] = 0.5
    log.friction_estimate[40:] = 0.4
    log.tip_cube_friction[:] = 0.4
    fig = plot_episode(log)
    (panel,) = [ax for ax in fig.axes if ax.get_title() == "planned cube mass and friction"]
    grams = [line.get_ydata() for line in panel.get_lines()]
    assert np.nanmax(grams[0]) == pytest.approx(120.0) and np.all(grams[1] == 120.0)
    (right,) = [ax for ax in fig.axes if ax.get_ylabel() == "tip-cube friction"]
    assert [line.get_label() for line in right.get_lines()] == ["mu estimate", "true mu"]
    plt.close(fig)
    fig = plot_episode(synthetic_log())  # no estimates: said so
    assert "no online estimates" in [ax.get_title() for ax in fig.axes]
    plt.close(fig)


def test_write_plot_and_cli(tmp_path, capsys):
    path = tmp_path / "log.npz"
    synthetic_log().save(path)
    out = write_episode_plot(path)
    assert out == tmp_path / "log.png" and out.stat().st_size > 1000
    assert main(["plot", str(path), "--out", str(tmp_path / "cli.png")]) == 0
    assert (tmp_path / "cli.png").is_file()
    assert "plot written" in capsys.readouterr().out


def test_missing_log(tmp_path):
    with pytest.raises(handqp.HandQPError, match="does not exist"):
        write_episode_plot(tmp_path / "missing.npz")
