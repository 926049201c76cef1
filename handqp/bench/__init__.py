"""handqp.bench: pseudo-inverse versus QP on the RRC 2021 task.

``handqp bench`` (or ``python benchmarks/pinv_vs_qp.py``) runs seeded episodes of
every controller configuration (:data:`CONFIGS`) under stress variants
(:data:`VARIANTS`) in a process pool or as Ray tasks, stores each finished episode at
once (resumable, also across executors), and writes a markdown table, strict JSON
with every number and PNG plots; ``handqp bench --report DIR`` writes them from the
stored episodes alone.
"""

from handqp.bench.aggregation import aggregate
from handqp.bench.arguments import check_benchmark_arguments
from handqp.bench.configs import (
    COMPARISON_CONFIGS,
    CONFIGS,
    DEFAULT_CONFIGS,
    VARIANTS,
    ControllerConfig,
    Variant,
    variant_trajectory,
)
from handqp.bench.episode_job import EpisodeJob, run_job
from handqp.bench.metrics import (
    joint_limit_excess,
    reward_statistics,
    time_to_first_goal,
    torque_limit_excess,
)
from handqp.bench.report import markdown_table, write_report
from handqp.bench.runner import run_benchmark, stored_episodes

__all__ = [
    "COMPARISON_CONFIGS",
    "CONFIGS",
    "DEFAULT_CONFIGS",
    "VARIANTS",
    "ControllerConfig",
    "EpisodeJob",
    "Variant",
    "aggregate",
    "check_benchmark_arguments",
    "joint_limit_excess",
    "markdown_table",
    "reward_statistics",
    "run_benchmark",
    "run_job",
    "stored_episodes",
    "time_to_first_goal",
    "torque_limit_excess",
    "variant_trajectory",
    "write_report",
]
