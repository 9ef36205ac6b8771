"""Reference returns (random policy and frozen expert) and the normalized score.

The numbers are frozen in ``ifo_bench/data/references.json``, each with the command that
computed it; ``ifo-bench references compute`` recomputes them.
"""

from __future__ import annotations

import json
import platform
import time
from importlib import resources
from pathlib import Path
from typing import Iterable

import gymnasium as gym
import numpy as np
from numpy.typing import ArrayLike

from ifo_bench.envs.registration import TASKS, get_env_id, task_of
from ifo_bench.fileio import atomic_write_json
from ifo_bench.rollout import UniformRandomPolicy, policy_returns, run_episode

#: Reset seeds of the reference evaluations (disjoint from demo and protocol seeds).
RANDOM_SEEDS = tuple(range(30_000, 30_100))
EXPERT_EVAL_SEEDS = tuple(range(20_000, 20_100))
REFERENCES_PATH = Path(str(resources.files("ifo_bench"))) / "data" / "references.json"


def random_returns(task: str, seeds: Iterable[int] = RANDOM_SEEDS) -> list[float]:
    """Returns of uniform random actions, one episode per seed (the action generator is
    seeded with the episode's seed too)."""
    env = gym.make(get_env_id(task))
    dim = env.action_space.shape[0]
    returns = [run_episode(env, UniformRandomPolicy(dim, seed), seed).episode_return for seed in seeds]
    env.close()
    return returns


def expert_returns(task: str, seeds: Iterable[int] = EXPERT_EVAL_SEEDS) -> list[float]:
    """Returns of the frozen expert, deterministic, one episode per seed."""
    from ifo_bench.experts import load_expert

    return policy_returns(get_env_id(task), load_expert(get_env_id(task)), seeds)


def load_references() -> dict:
    """The frozen reference returns, ``{task: {"random": {...}, "expert": {...}}}`` (empty if none)."""
    if not REFERENCES_PATH.exists():
        return {}
    return json.loads(REFERENCES_PATH.read_text())


def reference_returns(env_id: str) -> tuple[float, float]:
    """The frozen reference returns that normalized scores are measured against.

    Args:
        env_id: an ifo-bench id; a pixel id gives its task's returns.

    Returns:
        ``(random, expert)``: the mean episode returns of the uniform random policy and of
        the frozen expert.

    Raises:
        ValueError: an id that is not ifo-bench's.
        LookupError: no reference recorded for the task (the message gives the command that
            computes it).
    """
    task = task_of(env_id)
    refs = load_references().get(task, {})
    missing = [k for k in ("random", "expert") if k not in refs]
    if missing:
        raise LookupError(
            f"no frozen {' and '.join(missing)} reference return for {task} in {REFERENCES_PATH}; "
            f"compute it with: ifo-bench references compute --task {task}"
        )
    return refs["random"]["mean"], refs["expert"]["mean"]


def normalized_score(env_id: str, returns: float | ArrayLike) -> float | np.ndarray:
    """``(R - R_random) / (R_expert - R_random)``: random = 0, expert = 1, not clipped.

    Args:
        env_id: an ifo-bench id (pixel ids score against their task's references).
        returns: one episode return, or an array of them.

    Returns:
        A float for one return, else an array of the same shape.

    Raises:
        ValueError: an unknown id, no returns, or a non-finite return.
        LookupError: no reference recorded for the task.
    """
    values = np.asarray(returns, dtype=np.float64)
    if values.size == 0:
        raise ValueError(f"normalized_score({env_id!r}, ...) got no returns; pass at least one")
    if not np.isfinite(values).all():
        raise ValueError(f"normalized_score({env_id!r}, ...) got a non-finite return: {values.tolist()}")
    random, expert = reference_returns(env_id)
    scores = (values - random) / (expert - random)
    return float(scores) if scores.ndim == 0 else scores


def compute_references(tasks: Iterable[str], which: Iterable[str]) -> dict:
    """Recompute and store the chosen references; returns the updated table."""
    table = load_references()
    for task in tasks:
        for kind in which:
            start = time.time()
            seeds = RANDOM_SEEDS if kind == "random" else EXPERT_EVAL_SEEDS
            returns = random_returns(task, seeds) if kind == "random" else expert_returns(task, seeds)
            table.setdefault(task, {})[kind] = {
                "mean": float(np.mean(returns)),
                "std": float(np.std(returns)),
                "episodes": len(returns),
                "seeds": f"{seeds[0]}..{seeds[-1]}",
                "policy": "uniform random actions in [-1, 1]" if kind == "random" else "frozen expert, deterministic",
                "command": f"ifo-bench references compute --task {task} --which {kind}",
                "machine": f"{platform.machine()} {platform.system()}, python {platform.python_version()}",
                "wall_s": round(time.time() - start, 1),
            }
            atomic_write_json(REFERENCES_PATH, {t: table[t] for t in TASKS if t in table})
    return table
