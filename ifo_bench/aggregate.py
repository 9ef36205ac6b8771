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


def stratified_resamples(rng: np.random.Generator, sizes: list[int], reps: int) -> np.ndarray:
    """``[reps, sum(sizes)]`` indices: row ``r`` holds, task after task, ``rng.integers(0, n, n)``
    for each task's run count ``n``, exactly as ``reps`` rounds of those calls would draw them.

    Drawn in one call: numpy's bounded integers are Lemire's method on the generator's 32-bit
    stream, so the raw words are drawn at once and mapped the same way (a task of one run
    draws no word); in the rare case that Lemire would have rejected a word (probability below
    ``n / 2**32`` per draw), the calls are replayed one by one from the same generator state.
    """
    bounds = np.repeat(np.asarray(sizes, dtype=np.uint64), sizes)
    drawn = bounds > 1
    state = rng.bit_generator.state
    words = rng.integers(0, 2**32 - 1, size=(reps, int(drawn.sum())), dtype=np.uint32, endpoint=True)
    products = words.astype(np.uint64) * bounds[drawn]
    if np.any((products & np.uint64(0xFFFFFFFF)) < (np.uint64(2**32) - bounds[drawn]) % bounds[drawn]):
        rng.bit_generator.state = state
        return np.array([np.concatenate([rng.integers(0, n, n) for n in sizes]) for _ in range(reps)]).reshape(reps, -1)
    indices = np.zeros((reps, len(bounds)), dtype=np.int64)
    indices[:, drawn] = products >> np.uint64(32)
    return indices


def stratified_bootstrap_ci(
    scores_by_task: list[np.ndarray], reps: int = 2000, confidence: float = 0.95, seed: int = 0
) -> tuple[float, float, float]:
    """``(IQM, low, high)``; the interval is the bootstrap percentile interval, widened to
    contain the point estimate should resampling ever leave it outside. Each resample draws
    every task's runs with replacement from that task alone (all ``reps`` at once)."""
    tasks = [np.asarray(s, dtype=np.float64) for s in scores_by_task if len(s)]
    pooled = np.concatenate(tasks)
    point = iqm(pooled)
    sizes = [len(s) for s in tasks]
    starts = np.repeat(np.cumsum([0] + sizes[:-1]), sizes)  # where each position's task begins in pooled
    samples = np.sort(pooled[stratified_resamples(np.random.default_rng(seed), sizes, reps) + starts], axis=1)
    cut = int(0.25 * samples.shape[1])
    stats = samples[:, cut: samples.shape[1] - cut].mean(axis=1)
    alpha = (1 - confidence) / 2
    low, high = np.quantile(stats, [alpha, 1 - alpha])
    return point, float(min(low, point)), float(max(high, point))


def _one_version_each(ok: pd.DataFrame) -> None:
    """Refuse a frame that holds two versions of one agent: a table never averages them."""
    if "agent_version" not in ok:
        return
    versions = ok.groupby("agent")["agent_version"].nunique()
    mixed = versions[versions > 1]
    if not mixed.empty:
        agent = mixed.index[0]
        found = sorted(ok.loc[ok["agent"] == agent, "agent_version"].astype(str).unique())
        raise ValueError(f"the rows hold versions {', '.join(found)} of {agent}; scores of different versions are "
                         "never averaged: keep one version's rows (retire the others to leaderboard/archive/)")


def per_task(frame: pd.DataFrame) -> pd.DataFrame:
    """Mean and std of the normalized score over seeds, per agent, task and demo count
    (a ``ValueError`` for rows of two versions of one agent)."""
    ok = frame[frame["status"] == "ok"]
    _one_version_each(ok)
    grouped = ok.groupby(["agent", "obs_type", "task", "n_demos"])["normalized_score"]
    return grouped.agg(mean="mean", std="std", seeds="count").reset_index().fillna({"std": 0.0})


def across_tasks(frame: pd.DataFrame, reps: int = 2000) -> pd.DataFrame:
    """IQM and 95% CI across tasks, per agent, observation type and demo count (each
    group's tasks in name order: the order in which the bootstrap draws them)."""
    columns = ["agent", "obs_type", "n_demos", "tasks", "runs", "iqm", "ci_low", "ci_high"]
    ok = frame[frame["status"] == "ok"]
    _one_version_each(ok)
    scores = ok["normalized_score"].to_numpy(dtype=np.float64)
    by_task: dict[tuple, list[np.ndarray]] = {}
    # one pass over the sorted (agent, obs_type, n_demos, task) groups, row positions only
    for (agent, obs_type, n_demos, _task), positions in sorted(
            ok.groupby(["agent", "obs_type", "n_demos", "task"]).indices.items()):
        by_task.setdefault((agent, obs_type, n_demos), []).append(scores[positions])
    rows = []
    for (agent, obs_type, n_demos), tasks in by_task.items():
        point, low, high = stratified_bootstrap_ci(tasks, reps=reps)
        rows.append({"agent": agent, "obs_type": obs_type, "n_demos": n_demos, "tasks": len(tasks),
                     "runs": sum(len(t) for t in tasks), "iqm": point, "ci_low": low, "ci_high": high})
    return pd.DataFrame(rows, columns=columns)
