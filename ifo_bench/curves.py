"""Learning curves: the points an agent records during training, one CSV per run.

A results file ``results/x.csv`` keeps its runs' curves in ``results/x.curves/``, one file
per run named after the run's key. Each point has the env steps and wall time at which it
was recorded, the agent's metrics, and, where the agent reported ``train_return`` (the env
return of its training episodes, from its stochastic policy), ``train_score``: that return
normalized with the task's frozen references. From them, :func:`time_to_threshold` finds the
env steps and seconds an agent needed to reach a score (the issue's 0.9 of expert).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pandas as pd

from ifo_bench.fileio import atomic_write_bytes
from ifo_bench.results import read_results
from ifo_bench.scoring import normalized_score


def curves_dir(results_path: Path) -> Path:
    """The folder of a results file's learning curves: ``results/x.csv`` -> ``results/x.curves/``."""
    results_path = Path(results_path)
    return results_path.with_name(results_path.stem + ".curves")


def curve_name(row: dict) -> str:
    """A run's curve file name, from its key (agent, version, protocol, task, demos, seed)."""
    key = (f"{row['agent']}-{row['agent_version']}-{row['protocol']}-{row['env_id']}-"
           f"{row['n_demos']}demos-seed{row['seed']}")
    return re.sub(r"[^A-Za-z0-9._-]+", "_", key) + ".csv"


def partial_curve_path(results_path: Path, row: dict) -> Path:
    """Where a running run's points are appended as they come (JSON lines), so that a run
    that is killed keeps its curve so far; replaced by the CSV when the run ends."""
    return curves_dir(results_path) / (curve_name(row).removesuffix(".csv") + ".partial.jsonl")


def append_point(results_path: Path, row: dict, point: dict) -> None:
    """Append one learning-curve point to a running run's partial curve (JSON lines)."""
    path = partial_curve_path(results_path, row)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("a") as handle:
        handle.write(json.dumps(point) + "\n")


def curve_bytes(row: dict, points: list[dict]) -> bytes | None:
    """A run's curve file as :func:`write_curve` writes it (``None``: no points, no file)."""
    if not points:
        return None
    frame = pd.DataFrame(points)
    if "train_return" in frame:  # points without training episodes (NaN) get no score
        returns = frame["train_return"].to_numpy(dtype=float)
        finite = np.isfinite(returns)
        scores = np.full(len(returns), np.nan)
        if finite.any():
            scores[finite] = normalized_score(row["env_id"], returns[finite])
        frame["train_score"] = scores
    return frame.to_csv(index=False).encode()


def write_curve(results_path: Path, row: dict, points: list[dict]) -> Path | None:
    """Write one run's curve atomically (nothing if the agent recorded no points)."""
    data = curve_bytes(row, points)
    if data is None:
        return None
    path = curves_dir(results_path) / curve_name(row)
    atomic_write_bytes(path, data)
    partial_curve_path(results_path, row).unlink(missing_ok=True)
    return path


def read_curves(results_path: Path, directory: Path | None = None) -> pd.DataFrame:
    """Every curve of a results file's runs, with the run's key columns, in one frame
    (``directory``: where the curves are, default ``curves_dir(results_path)``)."""
    frames = []
    results_path = Path(results_path)
    if not results_path.exists():
        return pd.DataFrame()
    directory = curves_dir(results_path) if directory is None else Path(directory)
    for row in read_results(results_path).to_dict("records"):
        path = directory / curve_name(row)
        if path.exists():
            curve = pd.read_csv(path)
            for key in ("agent", "protocol", "env_id", "task", "obs_type", "n_demos", "seed"):
                curve[key] = row[key]
            frames.append(curve)
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def smoothed_train_score(curve: pd.DataFrame, window: int = 5) -> pd.Series:
    """The running mean of one run's ``train_score`` over ``window`` points (fewer at the
    start): the curve the efficiency table and the failure-mode table read."""
    return curve["train_score"].rolling(window, min_periods=1).mean()


def time_to_threshold(curve: pd.DataFrame, threshold: float = 0.9, window: int = 5) -> tuple[float, float]:
    """``(env_steps, wall_time_s)`` at which the running mean of ``train_score`` over
    ``window`` points first reaches ``threshold``; ``(nan, nan)`` if it never does."""
    if "train_score" not in curve or curve["train_score"].isna().all():
        return float("nan"), float("nan")
    smooth = smoothed_train_score(curve, window).to_numpy()
    hits = np.flatnonzero(smooth >= threshold)
    if not len(hits):
        return float("nan"), float("nan")
    first = curve.iloc[hits[0]]
    return float(first["env_steps"]), float(first["wall_time_s"])


def late_means(curve: pd.DataFrame, columns: list[str], fraction: float = 0.1) -> dict[str, float]:
    """Each column's mean over the last ``fraction`` of one run's curve points (at least the
    last point): where a run ended up, e.g. ``d_imitator_before`` near 1 shows a discriminator
    that tells the imitator apart to the end. A column the curve lacks gives NaN."""
    if not 0 < fraction <= 1:
        raise ValueError(f"fraction must be in (0, 1], not {fraction}")
    tail = curve.sort_values("env_steps").tail(max(1, round(len(curve) * fraction)))
    return {c: float(tail[c].mean()) if c in tail else float("nan") for c in columns}


def efficiency(curves: pd.DataFrame, threshold: float = 0.9) -> pd.DataFrame:
    """Per agent, observation type, task and demo count: how many runs' training score reached
    ``threshold`` and the median env steps and wall-clock seconds they needed (over the runs
    that did).

    Runs of the low-dim protocols pool, as in the score tables: a (task, demo count, seed) run
    is the same experiment under quick and full (same budget and evaluation). A pixel run is
    another experiment (other observations, twice the budget): its own row."""
    columns = ["agent", "obs_type", "task", "n_demos", "runs", "reached", "median_env_steps", "median_wall_time_s"]
    if curves.empty:
        return pd.DataFrame(columns=columns)
    rows = []
    if "train_score" in curves:  # runs without training episodes (e.g. BCO's) have no curve to read
        curves = curves.groupby(["agent", "protocol", "task", "n_demos", "seed"]).filter(
            lambda run: run["train_score"].notna().any())
    for (agent, obs_type, task, n_demos), group in curves.groupby(["agent", "obs_type", "task", "n_demos"]):
        hits = [time_to_threshold(run, threshold) for _, run in group.groupby(["protocol", "seed"])]
        reached = [h for h in hits if not np.isnan(h[0])]
        rows.append({
            "agent": agent, "obs_type": obs_type, "task": task, "n_demos": n_demos, "runs": len(hits),
            "reached": len(reached),
            "median_env_steps": float(np.median([h[0] for h in reached])) if reached else float("nan"),
            "median_wall_time_s": float(np.median([h[1] for h in reached])) if reached else float("nan"),
        })
    return pd.DataFrame(rows, columns=columns)
