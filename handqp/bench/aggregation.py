"""The benchmark table: every episode's metrics grouped per variant and configuration."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from handqp.bench.metrics import reward_statistics

__all__ = ["aggregate"]


def aggregate(episodes: Sequence[dict[str, object]]) -> dict[str, dict[str, dict[str, object]]]:
    """Per variant and configuration: reward statistics and the other metrics."""
    grouped: dict[tuple[str, str], list[dict[str, object]]] = {}
    for e in episodes:
        grouped.setdefault((str(e["variant"]), str(e["config"])), []).append(e)
    table: dict[str, dict[str, dict[str, object]]] = {}
    for (variant, config), rows in sorted(grouped.items()):
        rows = sorted(rows, key=lambda r: int(r["seed"]))  # type: ignore[call-overload]

        def column(key: str, rows: list[dict[str, object]] = rows) -> np.ndarray:
            values = [r.get(key) for r in rows]
            return np.array([math.nan if v is None else float(v) for v in values])  # type: ignore[arg-type]

        first = column("time_to_first_goal_s")
        closure, held = column("force_closure_fraction"), column("force_closure_steps")
        measured = np.isfinite(closure) & (held > 0)
        errors = column("force_error_median")
        errors_p95 = column("force_error_p95")
        planned = np.isfinite(errors)
        reached = first[np.isfinite(first)]
        table.setdefault(variant, {})[config] = {
            "reward": reward_statistics(column("cumulative_reward")),
            "drops": int(column("drops").sum()),
            "regrasps": int(column("regrasps").sum()),
            "first_goal_reached": int(reached.size),
            "time_to_first_goal_s_median": float(np.median(reached)) if reached.size else None,
            "clipped_fraction": float(column("clipped_fraction").mean()),
            "fallbacks": int(column("fallbacks").sum()),
            "max_slack": float(column("max_slack").max()),
            "joint_limit_excess_rad": float(column("joint_limit_excess_rad").max()),
            "torque_limit_excess_Nm": float(column("torque_limit_excess_Nm").max()),
            "step_time_median_us": float(np.median(column("step_time_median_us"))),
            "step_time_p99_us": float(np.median(column("step_time_p99_us"))),
            "real_time_factor": float(np.median(column("real_time_factor"))),
            # held steps whose measured tip forces close the grasp, over all episodes
            "force_closure_fraction": (
                float(np.sum(closure[measured] * held[measured]) / np.sum(held[measured]))
                if measured.any()
                else None
            ),
            # planned-force error [N]: the median over episodes of their median and p95
            "force_error_median_N": float(np.median(errors[planned])) if planned.any() else None,
            "force_error_p95_N": float(np.median(errors_p95[planned])) if planned.any() else None,
            "seeds": [int(r["seed"]) for r in rows],  # type: ignore[call-overload]
        }
    return table
