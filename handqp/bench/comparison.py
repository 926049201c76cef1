"""Paired comparison: each QP configuration against its pseudo-inverse baseline.

Every configuration sees the same trajectory for a seed, so the per-seed difference of
the cumulative rewards removes the trajectory's own difficulty (which varies far more
between seeds than between controllers). Its mean, standard error and 95 % t interval
say whether a difference of means is more than the noise of a few chaotic episodes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from handqp.bench.configs import CONFIGS

__all__ = ["baseline_of", "paired_comparisons", "paired_difference"]


def paired_difference(candidate: Sequence[float], baseline: Sequence[float]) -> dict[str, float]:
    """Statistics of the per-seed difference candidate - baseline (higher: candidate better).

    Returns:
        n, mean, se (standard error of the mean, ddof 1), ci_low and ci_high (95 % t
        interval; NaN for n < 2), better and worse (seeds where the candidate's reward
        is higher or lower).
    """
    d = np.asarray(candidate, dtype=float) - np.asarray(baseline, dtype=float)
    n = int(d.size)
    if n == 0:
        nan = math.nan
        return {
            "n": 0,
            "mean": nan,
            "se": nan,
            "ci_low": nan,
            "ci_high": nan,
            "better": 0,
            "worse": 0,
        }
    mean = float(d.mean())
    se = float(d.std(ddof=1) / math.sqrt(n)) if n > 1 else math.nan
    from scipy import stats  # imported here: it costs about 1 s, and workers never need it

    half = float(stats.t.ppf(0.975, n - 1)) * se if n > 1 else math.nan
    return {
        "n": n,
        "mean": mean,
        "se": se,
        "ci_low": mean - half,
        "ci_high": mean + half,
        "better": int((d > 0).sum()),
        "worse": int((d < 0).sum()),
    }


def baseline_of(config: str) -> str | None:
    """The pseudo-inverse configuration with the QP configuration's grasp and
    interpolation and no extra options, or None (not a QP, or no such baseline). A QP
    configuration is one of the fingertip QP (``inner="qp"``) or of the whole-hand QP
    (``"wholehand"``: ``wholehand-triangle`` runs without interpolation, so its
    baseline is ``pinv-triangle-nointerp``)."""
    c = CONFIGS.get(config)
    if c is None or c.inner not in ("qp", "wholehand"):
        return None
    for name, other in CONFIGS.items():
        if (
            other.inner == "pinv"
            and other.grasp == c.grasp
            and other.interpolation == c.interpolation
            and not other.options
        ):
            return name
    return None


def paired_comparisons(
    episodes: Sequence[dict[str, object]],
) -> dict[str, dict[str, dict[str, float]]]:
    """Per variant, for every QP configuration whose baseline ran too: the paired
    statistics (:func:`paired_difference`) over the seeds both ran."""
    rewards: dict[tuple[str, str], dict[int, float]] = {}
    for e in episodes:
        key = (str(e["variant"]), str(e["config"]))
        seed, reward = e["seed"], e["cumulative_reward"]
        rewards.setdefault(key, {})[int(seed)] = float(reward)  # type: ignore[call-overload,arg-type]
    result: dict[str, dict[str, dict[str, float]]] = {}
    for (variant, config), by_seed in sorted(rewards.items()):
        baseline = baseline_of(config)
        base = rewards.get((variant, baseline)) if baseline else None
        if not base:
            continue
        seeds = sorted(set(by_seed) & set(base))
        if not seeds:
            continue
        stats_ = paired_difference([by_seed[s] for s in seeds], [base[s] for s in seeds])
        result.setdefault(variant, {})[f"{config} - {baseline}"] = stats_
    return result
