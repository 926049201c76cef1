"""handqp.bench: pseudo-inverse versus QP on the RRC 2021 task.

``handqp bench`` (or ``python benchmarks/pinv_vs_qp.py``) runs seeded episodes of
every controller configuration (:data:`CONFIGS`) under stress variants
(:data:`VARIANTS`), stores each finished episode at once (resumable), and writes a
markdown table, JSON with every number and PNG plots.
"""

from handqp.bench.configs import (
    CONFIGS,
    DEFAULT_CONFIGS,
    VARIANTS,
    ControllerConfig,
    Variant,
    variant_trajectory,
)
from handqp.bench.metrics import (
    joint_limit_excess,
    reward_statistics,
    time_to_first_goal,
    torque_limit_excess,
)
from handqp.bench.report import markdown_table, write_report
from handqp.bench.runner import EpisodeJob, aggregate, run_benchmark, run_job

__all__ = [
    "CONFIGS",
    "DEFAULT_CONFIGS",
    "VARIANTS",
    "ControllerConfig",
    "EpisodeJob",
    "Variant",
    "aggregate",
    "joint_limit_excess",
    "markdown_table",
    "reward_statistics",
    "run_benchmark",
    "run_job",
    "time_to_first_goal",
    "torque_limit_excess",
    "variant_trajectory",
    "write_report",
]
