"""Aggregating normalized scores, as the paper and rliable do.

- per task and demo count: mean ± std over seeds (the paper's bars and error bars);
- across tasks: the interquartile mean (IQM, the mean of the middle 50% of all runs'
  scores) with a 95% stratified-bootstrap confidence interval: each bootstrap sample
  resamples the runs of every task separately, with replacement (Agarwal et al., 2021);
- rliable's other recommended views: performance profiles (the fraction of runs above each
  score τ) and the probability of improvement P(X > Y) between two agents, each with the
  same stratified-bootstrap interval.

The point estimates are rliable's (1.2.0) to the last digit (``tests/test_aggregate.py``
holds values it computed); rliable itself is no dependency: its intervals fail on today's
arch and pandas (``arch<8`` breaks on pandas 3, arch 8 refuses rliable's ``random_state``).
"""

from __future__ import annotations

import itertools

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
    point = iqm(np.concatenate(tasks))
    samples = np.sort(np.concatenate(_resampled(tasks, reps, np.random.default_rng(seed)), axis=1), axis=1)
    cut = int(0.25 * samples.shape[1])
    low, high = _interval(samples[:, cut: samples.shape[1] - cut].mean(axis=1), point, confidence)
    return point, float(low), float(high)


def score_distribution(scores_by_task: list[np.ndarray], taus: np.ndarray) -> np.ndarray:
    """The performance profile at each ``τ`` of ``taus``: the fraction of a task's runs that
    score above ``τ``, averaged over tasks (rliable's run-score distribution; with as many
    runs on every task, the fraction of all runs)."""
    thresholds = np.asarray(taus, dtype=np.float64)
    return np.mean([(np.asarray(s, dtype=np.float64)[:, None] > thresholds).mean(axis=0) for s in scores_by_task],
                   axis=0)


def probability_of_improvement(x_by_task: list[np.ndarray], y_by_task: list[np.ndarray]) -> float:
    """P(X > Y): on each task, the chance that a run of X scores above a run of Y (ties count
    a half: the Mann-Whitney U statistic over ``n·m``), averaged over the tasks."""
    return float(np.mean([_improvement(np.asarray(x, dtype=np.float64)[None], np.asarray(y, dtype=np.float64)[None])
                          for x, y in zip(x_by_task, y_by_task, strict=True)]))


def _improvement(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """P(X > Y) of one task for each row of ``x`` ``[reps, n]`` against the same row of ``y`` ``[reps, m]``."""
    above = (x[:, :, None] > y[:, None, :]).mean(axis=(1, 2))
    ties = (x[:, :, None] == y[:, None, :]).mean(axis=(1, 2))
    return above + 0.5 * ties


def _resampled(scores_by_task: list[np.ndarray], reps: int, rng: np.random.Generator) -> list[np.ndarray]:
    """Each task's runs, resampled with replacement ``reps`` times: ``[reps, n]`` per task."""
    tasks = [np.asarray(s, dtype=np.float64) for s in scores_by_task]
    indices = stratified_resamples(rng, [len(s) for s in tasks], reps)
    starts = np.cumsum([0] + [len(s) for s in tasks])
    return [s[indices[:, a:b]] for s, a, b in zip(tasks, starts[:-1], starts[1:], strict=True)]


def _interval(samples: np.ndarray, point: np.ndarray | float, confidence: float) -> tuple[np.ndarray, np.ndarray]:
    alpha = (1 - confidence) / 2
    low, high = np.quantile(samples, [alpha, 1 - alpha], axis=0)
    return np.minimum(low, point), np.maximum(high, point)


def score_distribution_ci(scores_by_task: list[np.ndarray], taus: np.ndarray, reps: int = 2000,
                          confidence: float = 0.95, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(profile, low, high)`` at each ``τ``: :func:`score_distribution` and its stratified-bootstrap interval."""
    point = score_distribution(scores_by_task, taus)
    thresholds = np.asarray(taus, dtype=np.float64)
    resampled = _resampled(scores_by_task, reps, np.random.default_rng(seed))
    samples = np.mean([(r[:, :, None] > thresholds).mean(axis=1) for r in resampled], axis=0)  # [reps, taus]
    low, high = _interval(samples, point, confidence)
    return point, low, high


def probability_of_improvement_ci(x_by_task: list[np.ndarray], y_by_task: list[np.ndarray], reps: int = 2000,
                                  confidence: float = 0.95, seed: int = 0) -> tuple[float, float, float]:
    """``(P(X > Y), low, high)``: :func:`probability_of_improvement` and its interval, each
    agent's runs resampled within each task, independently of the other's."""
    point = probability_of_improvement(x_by_task, y_by_task)
    rng = np.random.default_rng(seed)
    xs, ys = _resampled(x_by_task, reps, rng), _resampled(y_by_task, reps, rng)
    samples = np.mean([_improvement(x, y) for x, y in zip(xs, ys, strict=True)], axis=0)
    low, high = _interval(samples, point, confidence)
    return point, float(low), float(high)


def _groups(frame: pd.DataFrame) -> dict[tuple[str, str, int], dict[str, np.ndarray]]:
    """``(agent, obs_type, n_demos) -> {task: scores}`` of the finished rows (one version of
    each agent per task, a ``ValueError`` otherwise), the groups and each group's tasks in sorted order: the
    order in which the bootstraps draw them."""
    ok = frame[frame["status"] == "ok"]
    _one_version_each(ok)
    scores = ok["normalized_score"].to_numpy(dtype=np.float64)
    groups: dict[tuple[str, str, int], dict[str, np.ndarray]] = {}
    # one pass over the sorted (agent, obs_type, n_demos, task) groups, row positions only
    for (agent, obs_type, n_demos, task), positions in sorted(
            ok.groupby(["agent", "obs_type", "n_demos", "task"]).indices.items()):
        groups.setdefault((agent, obs_type, n_demos), {})[task] = scores[positions]
    return groups


#: The τ at which :func:`performance_profiles` evaluates (normalized score: random 0, expert 1).
PROFILE_TAUS = np.round(np.linspace(0.0, 1.2, 25), 3)


def performance_profiles(frame: pd.DataFrame, taus: np.ndarray = PROFILE_TAUS, reps: int = 2000) -> pd.DataFrame:
    """Per agent, observation type and demo count, the performance profile over its tasks at
    each ``τ``, with its 95% interval."""
    rows = []
    for (agent, obs_type, n_demos), tasks in _groups(frame).items():
        point, low, high = score_distribution_ci(list(tasks.values()), taus, reps=reps)
        rows += [{"agent": agent, "obs_type": obs_type, "n_demos": n_demos, "tasks": len(tasks), "tau": float(t),
                  "fraction": p, "ci_low": lo, "ci_high": hi}
                 for t, p, lo, hi in zip(taus, point, low, high, strict=True)]
    return pd.DataFrame(rows, columns=["agent", "obs_type", "n_demos", "tasks", "tau", "fraction", "ci_low", "ci_high"])


def improvement_table(frame: pd.DataFrame, agents: list[str] | None = None, reps: int = 2000) -> pd.DataFrame:
    """P(X > Y) with its 95% interval for each ordered pair of ``agents`` (default: all) that
    share an observation type and demo count, over the tasks both ran."""
    by_cell: dict[tuple[str, int], dict[str, dict[str, np.ndarray]]] = {}  # (obs_type, n_demos) -> agent -> tasks
    for (agent, obs_type, n_demos), tasks in _groups(frame).items():
        if agents is None or agent in agents:
            by_cell.setdefault((obs_type, n_demos), {})[agent] = tasks
    rows = []
    for (obs_type, n_demos), members in sorted(by_cell.items()):
        for x, y in itertools.permutations(members, 2):
            shared = sorted(set(members[x]) & set(members[y]))
            if not shared:
                continue
            point, low, high = probability_of_improvement_ci([members[x][t] for t in shared],
                                                             [members[y][t] for t in shared], reps=reps)
            rows.append({"agent": x, "other": y, "obs_type": obs_type, "n_demos": n_demos, "tasks": len(shared),
                         "probability": point, "ci_low": low, "ci_high": high})
    table = pd.DataFrame(rows, columns=["agent", "other", "obs_type", "n_demos", "tasks", "probability", "ci_low",
                                        "ci_high"])
    return table.sort_values(["agent", "obs_type", "n_demos", "other"], ignore_index=True)


def _one_version_each(ok: pd.DataFrame) -> None:
    """Refuse a frame that holds two versions of one agent on one task: a table never
    averages them (an agent's tasks may each hold another version: the board keeps one
    computation per agent and task, :mod:`ifo_bench.identity`)."""
    if "agent_version" not in ok:
        return
    versions = ok.groupby(["agent", "obs_type", "task"])["agent_version"].nunique()
    mixed = versions[versions > 1]
    if not mixed.empty:
        agent, obs_type, task = mixed.index[0]
        mine = (ok["agent"] == agent) & (ok["obs_type"] == obs_type) & (ok["task"] == task)
        found = sorted(ok.loc[mine, "agent_version"].astype(str).unique())
        raise ValueError(f"the rows hold versions {', '.join(found)} of {agent} on {task} ({obs_type}); scores of "
                         "different "
                         "versions are never averaged: keep one version's rows (retire the others to "
                         "leaderboard/archive/)")


def per_task(frame: pd.DataFrame) -> pd.DataFrame:
    """Mean and std of the normalized score over seeds, per agent, task and demo count
    (a ``ValueError`` for rows of two versions of one agent on one task)."""
    ok = frame[frame["status"] == "ok"]
    _one_version_each(ok)
    grouped = ok.groupby(["agent", "obs_type", "task", "n_demos"])["normalized_score"]
    return grouped.agg(mean="mean", std="std", seeds="count").reset_index().fillna({"std": 0.0})


def across_tasks(frame: pd.DataFrame, reps: int = 2000) -> pd.DataFrame:
    """IQM and 95% CI across tasks, per agent, observation type and demo count (each
    group's tasks in name order: the order in which the bootstrap draws them)."""
    columns = ["agent", "obs_type", "n_demos", "tasks", "runs", "iqm", "ci_low", "ci_high"]
    rows = []
    for (agent, obs_type, n_demos), by_task in _groups(frame).items():
        tasks = list(by_task.values())
        point, low, high = stratified_bootstrap_ci(tasks, reps=reps)
        rows.append({"agent": agent, "obs_type": obs_type, "n_demos": n_demos, "tasks": len(tasks),
                     "runs": sum(len(t) for t in tasks), "iqm": point, "ci_low": low, "ci_high": high})
    return pd.DataFrame(rows, columns=columns)
