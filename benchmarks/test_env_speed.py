"""Env stepping: each ifo-bench env against the original PyBullet env of its task.

    pytest benchmarks/test_env_speed.py --benchmark-only [--env-steps 5000 --env-rounds 5]

One core, uniform random actions, resets included, each env made with ``gym.make`` as a user
would; the baseline of each task's group is pybullet-envs-gymnasium's env, measured in the same
run (``python benchmarks/env_speed.py`` prints the same comparison as one table, interleaved).
"""

from __future__ import annotations

import gymnasium as gym
import pytest

import ifo_bench
from env_speed import benchmark_stepping, make_original, random_actions

KINDS = ["original", "ifo-bench", "ifo-bench-pixels"]


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("task", list(ifo_bench.TASKS))
def test_env_steps(benchmark, request, task: str, kind: str) -> None:
    options = request.config.getoption
    if kind == "original":
        env = make_original(task)
    else:
        env = gym.make(ifo_bench.get_env_id(task, "pixels" if kind == "ifo-bench-pixels" else "state"))
    steps = options("--pixel-steps") if kind == "ifo-bench-pixels" else options("--env-steps")
    benchmark.group = f"env steps: {task}"
    benchmark.extra_info.update(baseline=kind == "original", units=steps, unit="env steps")
    benchmark_stepping(benchmark, env, random_actions(env, steps, seed=0), options("--env-rounds"), warmup_rounds=1)
    env.close()
