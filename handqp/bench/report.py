"""Benchmark report: a markdown table, JSON with every number, and PNG plots."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path

from handqp.bench.comparison import paired_comparisons
from handqp.bench.environment import environment
from handqp.errors import InvalidLogFile
from handqp.files import strict_json, write_atomic, write_atomic_with

__all__ = ["SEED_PAPER_ROWS", "markdown_table", "paired_table", "write_plots", "write_report"]

SEED_PAPER_ROWS = (
    ("seed paper: PyBullet sim, CPC chuck (CG)", -7270.249, -6113.044, 2799.856),
    ("seed paper: real robot, CPC chuck (CG)", -17071.5, -17299.9, 4106.18),
    ("seed paper: real robot, CPC triangle (TG)", -9981.3, -9718.5, 1142.9),
)
"""The seed's reported cumulative rewards (mean, median, std); not run here."""


def _fmt(value: object, digits: int = 1) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def _percent(fraction: object) -> str:
    return "-" if fraction is None else _fmt(100 * float(fraction))  # type: ignore[arg-type]


def _pair(median: object, p95: object) -> str:
    return "-" if median is None else f"{_fmt(median, 2)}/{_fmt(p95, 2)}"


def markdown_table(table: dict[str, dict[str, dict[str, object]]]) -> str:
    """One markdown table per variant, the seed's rows beside the nominal one."""
    lines: list[str] = []
    header = (
        "| configuration | mean | median | std | n | drops | regrasps | first goal "
        "reached | t first goal [s] | clipped [%] | QP fallbacks | max slack | "
        "joint excess [rad] | torque excess [N m] | force closure [%] | "
        "force error median/p95 [N] | step median/p99 [us] | RTF |"
    )
    for variant, rows in table.items():
        lines += [f"### Variant: {variant}", "", header, "|" + "---|" * 18]
        for config, r in rows.items():
            rew = r["reward"]
            assert isinstance(rew, dict)
            lines.append(
                f"| {config} | {_fmt(rew['mean'])} | {_fmt(rew['median'])} | "
                f"{_fmt(rew['std'])} | {rew['n']} | {r['drops']} | {r['regrasps']} | "
                f"{r['first_goal_reached']}/{rew['n']} | "
                f"{_fmt(r['time_to_first_goal_s_median'], 2)} | "
                f"{_fmt(100 * float(r['clipped_fraction']))} | {r['fallbacks']} | "  # type: ignore[arg-type]
                f"{_fmt(r['max_slack'], 3)} | {_fmt(r['joint_limit_excess_rad'], 4)} | "
                f"{_fmt(r['torque_limit_excess_Nm'], 4)} | "
                f"{_percent(r.get('force_closure_fraction'))} | "
                f"{_pair(r.get('force_error_median_N'), r.get('force_error_p95_N'))} | "
                f"{_fmt(r['step_time_median_us'], 0)}/{_fmt(r['step_time_p99_us'], 0)} | "
                f"{_fmt(r['real_time_factor'], 1)} |"
            )
        if variant == "nominal":
            for name, mean, median, std in SEED_PAPER_ROWS:
                lines.append(
                    f"| *{name}* | {mean:.1f} | {median:.1f} | {std:.1f} | "
                    + ("8" if "real" in name else "-")
                    + " |"
                    + " - |" * 13
                )
        lines.append("")
    lines.append(
        "Reward: cumulative RRC 2021 reward over the episode (mean, median, population "
        "std over episodes). Seed-paper rows are quoted from the paper (PyBullet or the "
        "real robot, not MuJoCo) for scale; they were not run here. Force closure: the "
        "share of held steps whose measured tip forces lie in the friction cones (mu 0.5) "
        "with a normal force of at least 0.15 N on every finger (-: no force vectors "
        "measured, or not recorded by the run); "
        "force error: the distance between a measured and a planned tip force, for inner "
        "maps that plan contact forces."
    )
    return "\n".join(lines) + "\n"


def paired_table(paired: dict[str, dict[str, dict[str, float]]]) -> str:
    """The paired QP - pseudo-inverse differences (:mod:`handqp.bench.comparison`)."""
    if not paired:
        return ""
    lines = [
        "### Paired: QP minus its pseudo-inverse baseline, per seed",
        "",
        "| variant | comparison | n | mean difference | standard error | 95 % interval "
        "| QP better / worse |",
        "|" + "---|" * 7,
    ]
    for variant, rows in paired.items():
        for name, d in rows.items():
            lines.append(
                f"| {variant} | {name} | {d['n']} | {_fmt(d['mean'])} | {_fmt(d['se'])} | "
                f"{_fmt(d['ci_low'])} .. {_fmt(d['ci_high'])} | {d['better']} / {d['worse']} |"
            )
    lines += [
        "",
        "Difference of cumulative rewards on the same trajectories (positive: the QP "
        "is better); an interval that contains 0 means the benchmark cannot tell the "
        "two apart.",
        "",
    ]
    return "\n".join(lines)


def _save_figure(fig: object, path: Path) -> Path:
    return write_atomic_with(path, lambda handle: fig.savefig(handle, format="png", dpi=110))  # type: ignore[attr-defined]


def write_plots(
    out: Path,
    episodes: Sequence[dict[str, object]],
    table: dict[str, dict[str, dict[str, object]]],
    on_message: Callable[[str], None] | None = None,
) -> list[Path]:
    """Reward per configuration, cost over time and cube path of one episode (PNG).

    An episode log under ``out/logs`` that cannot be read is named through
    ``on_message`` and left out of the plot.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from handqp.plots import plot_cost, plot_cube_path
    from handqp.sim.episode import EpisodeLog

    paths: list[Path] = []
    plots = out / "plots"
    plots.mkdir(parents=True, exist_ok=True)
    for variant, rows in table.items():
        fig, ax = plt.subplots(figsize=(8, 4))
        names = list(rows)
        data = [
            [
                float(e["cumulative_reward"])  # type: ignore[arg-type]
                for e in episodes
                if e["variant"] == variant and e["config"] == name
            ]
            for name in names
        ]
        ax.boxplot(data)
        ax.set_xticks(range(1, len(names) + 1), names, rotation=20)
        ax.set_ylabel("cumulative reward")
        ax.set_title(f"RRC 2021 cumulative reward per configuration ({variant})")
        fig.tight_layout()
        path = _save_figure(fig, plots / f"reward_{variant}.png")
        plt.close(fig)
        paths.append(path)
    logs = sorted((out / "logs").glob("*.npz")) if (out / "logs").is_dir() else []
    by_variant: dict[str, list[Path]] = {}
    for p in logs:
        by_variant.setdefault(p.name.split("_")[0], []).append(p)
    for variant, files in by_variant.items():
        fig, (ax_cost, ax_path) = plt.subplots(1, 2, figsize=(12, 4.5))
        for p in files:
            try:
                log = EpisodeLog.load(p)
            except InvalidLogFile as err:
                if on_message is not None:
                    on_message(f"{err}; left out of the plots")
                continue
            label = p.stem.split("_", 1)[1]
            plot_cost(ax_cost, log, label=label)
            plot_cube_path(ax_path, log, label=label)
        ax_cost.set_title("cost over time, first episode")
        ax_cost.legend(fontsize=7)
        ax_path.set_title("cube path (top view) against goals")
        fig.tight_layout()
        path = _save_figure(fig, plots / f"episode_{variant}.png")
        plt.close(fig)
        paths.append(path)
    return paths


def write_report(
    out: Path,
    episodes: Sequence[dict[str, object]],
    table: dict[str, dict[str, dict[str, object]]],
    command: str,
    plots: bool = True,
    on_message: Callable[[str], None] | None = None,
) -> dict[str, Path]:
    """Write ``results.md``, ``results.json`` (strict JSON, missing values as
    ``null``, with the :func:`~handqp.bench.environment.environment` it ran in) and
    the plots into ``out``, each file atomically.

    Raises:
        OutputError: a file cannot be written.
    """
    out.mkdir(parents=True, exist_ok=True)
    paired = paired_comparisons(episodes)
    md = write_atomic(
        out / "results.md",
        f"Command: `{command}`\n\n" + markdown_table(table) + "\n" + paired_table(paired),
    )
    js = write_atomic(
        out / "results.json",
        strict_json(
            {
                "command": command,
                "environment": environment(),
                "summary": table,
                "paired": paired,
                "episodes": list(episodes),
            }
        )
        + "\n",
    )
    written = {"markdown": md, "json": js}
    if plots:
        for k, p in enumerate(write_plots(out, episodes, table, on_message)):
            written[f"plot{k}"] = p
    return written
