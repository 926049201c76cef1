"""Plots of one episode log: cost over time, tip forces, torques against limits, the
measured force closure, cube path.

The figure reads an :class:`~handqp.sim.episode.EpisodeLog` (the ``.npz`` that
``handqp run --log`` writes) and needs no simulator: the log holds the joint torques,
fingertip contact forces, cube positions and active goals of every step. Each panel is
a function that draws into a Matplotlib axis, so other reports can reuse them.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from handqp.errors import InvalidInput
from handqp.rrc.goal_space import ARENA_RADIUS, GOAL_RADIUS

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from handqp.sim.episode import EpisodeLog

__all__ = [
    "plot_cost",
    "plot_cube_path",
    "plot_episode",
    "plot_estimates",
    "plot_force_closure",
    "plot_tip_forces",
    "plot_torques",
    "write_episode_plot",
]


def plot_cost(ax: Axes, log: EpisodeLog, label: str | None = None) -> None:
    """RRC cost per step (reward = -cost) over time, with the goal changes marked."""
    ax.plot(log.t, -log.reward, lw=0.8, label=label)
    changes = np.flatnonzero(np.any(np.diff(log.goal, axis=0) != 0, axis=1)) + 1
    for k in changes.tolist():
        ax.axvline(log.t[k], color="0.7", lw=0.6, ls="--")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("RRC cost per step")
    ax.set_title(f"cost (cumulative reward {np.nansum(log.reward):.1f})")


def plot_tip_forces(
    ax: Axes, log: EpisodeLog, force_bounds: tuple[float, float] | None = None
) -> None:
    """Magnitude of the contact force on each fingertip [N] over time.

    Args:
        ax: the axis.
        log: the episode log.
        force_bounds: (f_min, f_max) normal-force bounds to draw dotted [N], e.g. the
            QP's :class:`~handqp.constraints.FrictionCone` bounds, or None.
    """
    magnitude = np.linalg.norm(log.tip_forces, axis=2)
    for i in range(magnitude.shape[1]):
        ax.plot(log.t, magnitude[:, i], lw=0.8, label=f"tip {i}")
    if force_bounds is not None:
        for bound in force_bounds:
            ax.axhline(float(bound), color="r", lw=0.8, ls=":")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("|f_i| [N]")
    ax.set_title("fingertip contact forces")
    ax.legend(fontsize=7, loc="upper right")


def plot_torques(ax: Axes, log: EpisodeLog, tau_max: np.ndarray | float | None = None) -> None:
    """Applied torque of every joint [N m] over time, with the limits +-tau_max dashed."""
    for j in range(log.tau_applied.shape[1]):
        ax.plot(log.t, log.tau_applied[:, j], lw=0.5)
    if tau_max is not None:
        limits = np.unique(np.broadcast_to(np.asarray(tau_max, dtype=float), log.tau.shape[1:]))
        for limit in limits.tolist():
            ax.axhline(limit, color="r", lw=0.8, ls="--")
            ax.axhline(-limit, color="r", lw=0.8, ls="--")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("tau [N m]")
    ax.set_title("applied joint torques (limits dashed)")


def plot_cube_path(ax: Axes, log: EpisodeLog, label: str | None = None) -> None:
    """Top view of the cube path against the goals, the arena and the goal disc."""
    ax.plot(log.cube_position[:, 0], log.cube_position[:, 1], lw=0.8, label=label)
    # Several logs may share the axis: draw goals and the arena circles once.
    if not any(c.get_label() == "goals" for c in ax.collections):
        goals = np.unique(log.goal[np.all(np.isfinite(log.goal), axis=1)], axis=0)
        ax.scatter(goals[:, 0], goals[:, 1], c="k", marker="x", s=40, label="goals")
        angle = np.linspace(0, 2 * np.pi, 200)
        for radius, style in ((ARENA_RADIUS, "-"), (GOAL_RADIUS, ":")):
            ax.plot(radius * np.cos(angle), radius * np.sin(angle), color="0.6", lw=0.8, ls=style)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("cube path (top view)")
    ax.legend(fontsize=7, loc="upper right")


def plot_force_closure(ax: Axes, log: EpisodeLog, window: float = 1.0) -> None:
    """Measured force closure over time: the share of held steps in each ``window``
    [s] whose measured tip forces close the grasp (``log.force_closure``), and the
    planned-force error [N] (``log.force_error``, right axis) where a plan exists."""
    closure = log.force_closure
    measured = np.isfinite(closure)
    t = log.t
    if measured.any():
        bins = np.floor((t - t[0]) / window).astype(int)
        held = np.bincount(bins, weights=measured.astype(float))
        closed = np.bincount(bins, weights=np.where(measured, closure, 0.0))
        centres = t[0] + (np.arange(held.size) + 0.5) * window
        shown = held > 0
        share = closed[shown] / held[shown]
        ax.step(centres[shown], 100 * share, where="mid", lw=0.8, label="closed [%]")
        total = 100 * float(np.nanmean(closure))
        ax.set_title(f"measured force closure ({total:.0f}% of {int(measured.sum())} held steps)")
    else:
        ax.set_title("measured force closure (no held step with force vectors)")
    ax.set_ylim(-5, 105)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"closed held steps per {window:g} s [%]")
    errors = log.force_error
    if np.isfinite(errors).any():
        right = ax.twinx()
        right.plot(t, errors, lw=0.5, color="C1", label="planned-force error [N]")
        right.set_ylabel("max_i |f_i - f_i plan| [N]")
        right.legend(fontsize=7, loc="lower right")


def plot_estimates(ax: Axes, log: EpisodeLog) -> None:
    """The cube mass [g] (left axis) and tip-cube friction coefficient (right axis)
    the controller planned with (``log.mass_estimate``, ``log.friction_estimate``),
    against the simulated ones (``log.cube_mass``, ``log.tip_cube_friction``, dashed)."""
    t = log.t
    shown = False
    if np.isfinite(log.mass_estimate).any():
        ax.plot(t, 1e3 * log.mass_estimate, lw=0.8, color="C0", label="mass estimate")
        shown = True
    if np.isfinite(log.cube_mass).any():
        ax.plot(t, 1e3 * log.cube_mass, lw=0.8, ls="--", color="C0", label="true mass")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("cube mass [g]")
    right = ax.twinx()
    if np.isfinite(log.friction_estimate).any():
        right.plot(t, log.friction_estimate, lw=0.8, color="C1", label="mu estimate")
        shown = True
    if np.isfinite(log.tip_cube_friction).any():
        right.plot(t, log.tip_cube_friction, lw=0.8, ls="--", color="C1", label="true mu")
    right.set_ylabel("tip-cube friction")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7, loc="upper left")
    if right.get_legend_handles_labels()[0]:
        right.legend(fontsize=7, loc="upper right")
    ax.set_title("planned cube mass and friction" if shown else "no online estimates")


def _plot_heights(ax: Axes, log: EpisodeLog) -> None:
    ax.plot(log.t, log.cube_position[:, 2], lw=0.8, label="cube z")
    ax.plot(log.t, log.goal[:, 2], lw=0.8, ls="--", color="k", label="goal z")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("z [m]")
    ax.set_title("cube height against the goal")
    ax.legend(fontsize=7, loc="upper right")


def plot_episode(
    log: EpisodeLog,
    tau_max: np.ndarray | float | None = None,
    title: str | None = None,
    force_bounds: tuple[float, float] | None = None,
) -> Figure:
    """A 2 x 4 figure of the episode: cost, tip forces, torques, measured force
    closure, cube path and height, joint speed, the planned cube mass and friction.

    Args:
        log: the episode log.
        tau_max: torque limits to draw [N m] (scalar or per joint), or None.
        title: figure title.
        force_bounds: (f_min, f_max) normal-force bounds to draw [N], or None.
    """
    if len(log) == 0:
        raise InvalidInput("the log is empty")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 4, figsize=(20, 8))
    plot_cost(axes[0, 0], log)
    plot_tip_forces(axes[0, 1], log, force_bounds)
    plot_torques(axes[0, 2], log, tau_max)
    plot_force_closure(axes[0, 3], log)
    plot_estimates(axes[1, 3], log)
    plot_cube_path(axes[1, 0], log, label="cube")
    _plot_heights(axes[1, 1], log)
    speed = np.linalg.norm(log.dq, axis=1)
    axes[1, 2].plot(log.t, speed, lw=0.8)
    axes[1, 2].set_xlabel("t [s]")
    axes[1, 2].set_ylabel("||dq|| [rad/s]")
    axes[1, 2].set_title("joint speed")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def write_episode_plot(
    log_path: str | Path,
    out: str | Path | None = None,
    tau_max: np.ndarray | float | None = None,
    force_bounds: tuple[float, float] | None = None,
    log: EpisodeLog | None = None,
) -> Path:
    """Load an episode log (``.npz``) and save :func:`plot_episode` as a figure.

    Args:
        log_path: the ``.npz`` written by ``handqp run --log``.
        out: figure path; its suffix gives the format (default: the log's path with
            ``.png``). Written atomically (:func:`handqp.files.write_atomic_with`).
        tau_max: torque limits to draw [N m].
        force_bounds: (f_min, f_max) normal-force bounds to draw [N].
        log: the log already loaded from ``log_path`` (None: load it).

    Returns:
        The figure's path.

    Raises:
        InvalidLogFile: the log is missing, damaged or not an episode log.
        OutputError: the figure cannot be written.
    """
    import matplotlib.pyplot as plt

    from handqp.files import write_atomic_with
    from handqp.sim.episode import EpisodeLog

    log_path = Path(log_path)
    if log is None:
        log = EpisodeLog.load(log_path)
    out = log_path.with_suffix(".png") if out is None else Path(out)
    fig = plot_episode(log, tau_max=tau_max, title=log_path.name, force_bounds=force_bounds)
    file_format = out.suffix.lstrip(".").lower() or "png"
    try:
        write_atomic_with(out, lambda handle: fig.savefig(handle, format=file_format, dpi=90))
    finally:
        plt.close(fig)
    return out
