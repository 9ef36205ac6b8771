"""What the on-policy core's micro-benchmarks (``value_fit.py``, ``trpo_step.py``) share: a
task's ``[rl]`` settings and its spaces' sizes, on one thread with a fixed seed."""

from __future__ import annotations

import argparse

import torch

import ifo_bench
from ifo_bench_agents.config import section, task_config
from ifo_bench_agents.policy_optimization import RLConfig


def task_and_repeats(doc: str, argv: list[str] | None, repeats: int) -> argparse.Namespace:
    """The micro-benchmarks' command line: ``--task`` (default Hopper) and ``--repeats``."""
    parser = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="Hopper", choices=list(ifo_bench.TASKS))
    parser.add_argument("--repeats", type=int, default=repeats)
    return parser.parse_args(argv)


def core_setup(task: str) -> tuple[RLConfig, int, int]:
    """``task``'s low-dim ``[rl]`` config and its observation and action sizes; one torch
    thread (as the agents run) and torch's seed 0."""
    torch.set_num_threads(1)
    torch.manual_seed(0)
    config = section(task_config(task, "state"), "rl", RLConfig)
    env = ifo_bench.make(ifo_bench.get_env_id(task))
    obs_dim, act_dim = env.observation_space.shape[0], env.action_space.shape[0]
    env.close()
    return config, obs_dim, act_dim
