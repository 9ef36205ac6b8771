"""Recording the frozen demonstrations: roll out a task's frozen expert for the recorded seeds
and write the demo file and its manifest (``ifo-bench demos regenerate``).

Apart from :mod:`ifo_bench.demos`, which reads and verifies the shipped demos, since recording
needs the expert (:mod:`ifo_bench.experts`) and the expert's check needs the demos' manifest.
"""

from __future__ import annotations

import platform
from pathlib import Path

import gymnasium as gym
import numpy as np

from ifo_bench.demo_check import Comparison, compare_demos
from ifo_bench.demos import DEMO_SEED_BASE, FORMAT_VERSION, N_DEMOS, _dir, cpu_kind, manifest_path
from ifo_bench.envs.registration import get_env_id
from ifo_bench.experts import expert_path, expert_sha256, load_expert
from ifo_bench.fileio import atomic_write_bytes, atomic_write_json, deterministic_npz_bytes, sha256_of
from ifo_bench.rollout import run_episode


def record_demos(task: str, n_demos: int = N_DEMOS) -> tuple[dict[str, np.ndarray], list]:
    """Roll out the frozen expert for the recorded seeds; returns the arrays and episodes."""
    env = gym.make(get_env_id(task))
    expert = load_expert(get_env_id(task), verify=False)  # the demos' manifest is what records its hash
    episodes = [run_episode(env, expert, DEMO_SEED_BASE + i, record=True) for i in range(n_demos)]
    env.close()
    arrays = {
        "episode_lengths": np.array([ep.length for ep in episodes], dtype=np.int64),
        "observations": np.concatenate([np.asarray(ep.observations, dtype=np.float32) for ep in episodes]),
        "sim_states": np.concatenate([np.asarray(ep.sim_states, dtype=np.float64) for ep in episodes]),
        "actions": np.concatenate([np.asarray(ep.actions, dtype=np.float32) for ep in episodes]),
        "rewards": np.concatenate([np.asarray(ep.rewards, dtype=np.float64) for ep in episodes]),
        "terminated": np.concatenate([np.asarray(ep.terminated, dtype=bool) for ep in episodes]),
        "truncated": np.concatenate([np.asarray(ep.truncated, dtype=bool) for ep in episodes]),
    }
    return arrays, episodes


def _versions() -> dict[str, str]:
    from importlib.metadata import version

    packages = {name: version(name) for name in ("ifo-bench", "numpy", "torch", "pybullet", "gymnasium")}
    return {"python": platform.python_version(), "platform": f"{platform.system()} {platform.machine()}", **packages}


def write_demos(task: str, n_demos: int = N_DEMOS, directory: Path | None = None) -> dict:
    """Record and write a task's demo file and manifest (npz first, then the manifest)."""
    arrays, episodes = record_demos(task, n_demos)
    name = f"{task}.npz"
    data = deterministic_npz_bytes(arrays)
    atomic_write_bytes(_dir(directory) / name, data)
    manifest = {
        "format_version": FORMAT_VERSION,
        "task": task,
        "env_id": get_env_id(task),
        "episodes": n_demos,
        "seeds": [ep.seed for ep in episodes],
        "lengths": [ep.length for ep in episodes],
        "returns": [ep.episode_return for ep in episodes],
        "expert": {
            "file": f"ifo_bench/data/experts/{expert_path(get_env_id(task)).name}",
            "sha256": expert_sha256(get_env_id(task)),
        },
        "command": f"ifo-bench demos regenerate --tasks {task} --demos {n_demos} --write",
        "versions": _versions(),
        "made_on": cpu_kind(),
        "files": {name: sha256_of(_dir(directory) / name)},
    }
    atomic_write_json(manifest_path(task, directory), manifest)
    return manifest


def regenerate(task: str, n_demos: int, directory: Path, reference_dir: Path | None = None) -> Comparison:
    """Re-roll the frozen expert into ``directory`` and compare with the shipped demos (or
    those in ``reference_dir``).

    Byte for byte where this CPU computes the expert bit for bit as the machine that made
    the reference did (the whole file for the full episode count, else every array of the
    first episodes); within the cross-CPU tolerances of :mod:`ifo_bench.demo_check` elsewhere.
    The returned :class:`~ifo_bench.demo_check.Comparison` says which, and why.
    """
    write_demos(task, n_demos, directory)
    return compare_demos(task, directory, reference_dir)
