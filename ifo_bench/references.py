"""Reference returns (random policy and frozen expert), the anchors of the normalized score
(:mod:`ifo_bench.scoring`).

The numbers are frozen in ``ifo_bench/data/references.json``, each with the command that
computed it, and checksummed in ``references.json.sha256`` beside it (``sha256sum -c``'s
format) like the demos and experts: every load verifies it, so an edited expert mean cannot
quietly rescale every score. ``ifo-bench references compute`` recomputes them and writes both.
"""

from __future__ import annotations

import json
import platform
import time
from collections.abc import Iterable
from importlib import resources
from pathlib import Path

import gymnasium as gym
import numpy as np

from ifo_bench.envs.registration import TASKS, get_env_id, task_of
from ifo_bench.fileio import atomic_write_bytes, atomic_write_json, sha256_of
from ifo_bench.rollout import UniformRandomPolicy, policy_returns, run_episode

#: Reset seeds of the reference evaluations (disjoint from demo and protocol seeds).
RANDOM_SEEDS = tuple(range(30_000, 30_100))
EXPERT_EVAL_SEEDS = tuple(range(20_000, 20_100))
REFERENCES_PATH = Path(str(resources.files("ifo_bench"))) / "data" / "references.json"


def random_returns(task: str, seeds: Iterable[int] = RANDOM_SEEDS) -> list[float]:
    """Returns of uniform random actions, one episode per seed (the action generator is
    seeded with the episode's seed too)."""
    env = gym.make(get_env_id(task))
    dim = gym.spaces.flatdim(env.action_space)
    returns = [run_episode(env, UniformRandomPolicy(dim, seed), seed).episode_return for seed in seeds]
    env.close()
    return returns


def expert_returns(task: str, seeds: Iterable[int] = EXPERT_EVAL_SEEDS) -> list[float]:
    """Returns of the frozen expert, deterministic, one episode per seed."""
    from ifo_bench.experts import load_expert

    return policy_returns(get_env_id(task), load_expert(get_env_id(task)), seeds)


class ReferencesIntegrityError(RuntimeError):
    """The frozen references are missing their checksum, corrupt, modified or malformed."""


def checksum_path() -> Path:
    """Where the references' sha256 is kept: ``references.json.sha256`` beside them."""
    return REFERENCES_PATH.with_name(REFERENCES_PATH.name + ".sha256")


def _refuse(problem: str) -> ReferencesIntegrityError:
    return ReferencesIntegrityError(
        f"the frozen references {REFERENCES_PATH} {problem}; restore them with git checkout -- "
        f"ifo_bench/data/references.json ifo_bench/data/references.json.sha256 (or reinstall ifo-bench); "
        f"ifo-bench references compute recomputes and re-checksums them on purpose"
    )


def load_references() -> dict:
    """The frozen reference returns, ``{task: {"random": {...}, "expert": {...}}}`` (empty if
    none), after checking them against their checksum.

    Raises:
        ReferencesIntegrityError: no checksum, a sha256 that does not match, or a file that
            is not a table of finite mean returns; the one-line message says how to restore it.
    """
    if not REFERENCES_PATH.exists():
        return {}
    checksum = checksum_path()
    if not checksum.exists():
        raise _refuse(f"have no checksum file ({checksum.name})")
    expected = (checksum.read_text(errors="replace").split() or [""])[0]
    actual = sha256_of(REFERENCES_PATH)
    if actual != expected:
        raise _refuse(f"are corrupt or were modified: expected sha256 {expected[:64]}, got {actual}")
    try:
        table = json.loads(REFERENCES_PATH.read_bytes())
    except json.JSONDecodeError as exc:
        raise _refuse(f"are not valid JSON ({exc.msg})") from None
    except UnicodeDecodeError as exc:
        raise _refuse(f"are not valid JSON ({exc.reason})") from None
    for task, kinds in table.items() if isinstance(table, dict) else [("(top level)", None)]:
        entries = kinds.values() if isinstance(kinds, dict) else [None]
        if not all(isinstance(e, dict) and isinstance(e.get("mean"), (int, float)) and np.isfinite(e["mean"])
                   for e in entries):
            raise _refuse(f"have a malformed entry for {task} (each needs a finite 'mean')")
    return table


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
            f"compute it with: ifo-bench references compute --tasks {task}"
        )
    return refs["random"]["mean"], refs["expert"]["mean"]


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
                "command": f"ifo-bench references compute --tasks {task} --which {kind}",
                "machine": f"{platform.machine()} {platform.system()}, python {platform.python_version()}",
                "wall_s": round(time.time() - start, 1),
            }
            write_references({t: table[t] for t in TASKS if t in table})
    return table


def write_references(table: dict) -> None:
    """Write the references and then their checksum (both atomically)."""
    atomic_write_json(REFERENCES_PATH, table)
    atomic_write_bytes(checksum_path(), f"{sha256_of(REFERENCES_PATH)}  {REFERENCES_PATH.name}\n".encode())
