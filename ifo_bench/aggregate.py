"""Aggregating normalized scores, as the paper and rliable do.

- per task and demo count: mean ± std over seeds (the paper's bars and error bars);
- across tasks: the interquartile mean (IQM, the mean of the middle 50% of all runs'
  scores) with a 95% stratified-bootstrap confidence interval: each bootstrap sample
  resamples the runs of every task separately, with replacement (Agarwal et al., 2021).
"""

from __future__ import annotations

import numpy as np
import pandas as pd


def iqm(scores: np.ndarray) -> float:
    """Interquartile mean: drop the lowest and highest 25% (``int(0.25 n)`` each), average the rest."""
    values = np.sort(np.asarray(scores, dtype=np.float64).ravel())
    cut = int(0.25 * len(values))
    return float(values[cut : len(values) - cut].mean())


def stratified_bootstrap_ci(
    scores_by_task: list[np.ndarray], reps: int = 2000, confidence: float = 0.95, seed: int = 0
) -> tuple[float, float, float]:
    """``(IQM, low, high)``; the interval is the bootstrap percentile interval, widened to
    contain the point estimate should resampling ever leave it outside."""
    tasks = [np.asarray(s, dtype=np.float64) for s in scores_by_task if len(s)]
    point = iqm(np.concatenate(tasks))
    rng = np.random.default_rng(seed)
    stats = np.empty(reps)
    for r in range(reps):
        stats[r] = iqm(np.concatenate([s[rng.integers(0, len(s), len(s))] for s in tasks]))
    alpha = (1 - confidence) / 2
    low, high = np.quantile(stats, [alpha, 1 - alpha])
    return point, float(min(low, point)), float(max(high, point))


def per_task(frame: pd.DataFrame) -> pd.DataFrame:
    """Mean and std of the normalized score over seeds, per agent, task and demo count."""
    ok = frame[frame["status"] == "ok"]
    grouped = ok.groupby(["agent", "obs_type", "task", "n_demos"])["normalized_score"]
    return grouped.agg(mean="mean", std="std", seeds="count").reset_index().fillna({"std": 0.0})


def across_tasks(frame: pd.DataFrame, reps: int = 2000) -> pd.DataFrame:
    """IQM and 95% CI across tasks, per agent, observation type and demo count."""
    ok = frame[frame["status"] == "ok"]
    rows = []
    for (agent, obs_type, n_demos), group in ok.groupby(["agent", "obs_type", "n_demos"]):
        by_task = [g["normalized_score"].to_numpy() for _, g in group.groupby("task")]
        point, low, high = stratified_bootstrap_ci(by_task, reps=reps)
        rows.append(
            {"agent": agent, "obs_type": obs_type, "n_demos": n_demos, "tasks": len(by_task),
             "runs": len(group), "iqm": point, "ci_low": low, "ci_high": high}
        )
    return pd.DataFrame(rows, columns=["agent", "obs_type", "n_demos", "tasks", "runs", "iqm", "ci_low", "ci_high"])
