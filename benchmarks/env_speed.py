"""Steps per second of every ifo-bench env next to the same task in pybullet-envs-gymnasium.

One core, uniform random actions, resets included (an episode that ends is reset at once),
each env driven through ``gym.make`` exactly as a user would. Every (env, repeat) is timed
in the same process, interleaved, and the table reports medians over the repeats.

    python benchmarks/env_speed.py                 # docs/speed.md's table
    python benchmarks/env_speed.py --steps 2000 --repeats 3 --tasks Hopper
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import gymnasium as gym
import numpy as np

import ifo_bench
from ifo_bench.envs.quiet import c_output_silenced
from ifo_bench.envs.registration import ORIGINAL_ENV_IDS


def random_actions(env: gym.Env, steps: int, seed: int) -> np.ndarray:
    """``steps`` uniform random actions of ``env``'s action space, drawn up front."""
    rng = np.random.default_rng(seed)
    space = env.action_space
    assert isinstance(space, gym.spaces.Box)
    return rng.uniform(space.low, space.high, size=(steps, *space.shape)).astype(np.float32)


def run_steps(env: gym.Env, actions: np.ndarray) -> None:
    """Step ``env`` through ``actions``, resetting at once when an episode ends (the timed loop)."""
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()


def benchmark_stepping(benchmark, env: gym.Env, actions: np.ndarray, rounds: int, **options) -> None:
    """Time :func:`run_steps` under pytest-benchmark, each round from a fresh episode of seed 0."""

    def fresh_episode():
        env.reset(seed=0)
        return (env, actions), {}

    benchmark.pedantic(run_steps, setup=fresh_episode, rounds=rounds, **options)


def steps_per_second(env: gym.Env, steps: int, seed: int) -> float:
    actions = random_actions(env, steps, seed)
    env.reset(seed=seed)
    start = time.perf_counter()
    run_steps(env, actions)
    return steps / (time.perf_counter() - start)


def make_original(task: str) -> gym.Env:
    """The original PyBullet env of ``task`` (pybullet-envs-gymnasium, the test extra), reset once."""
    import pybullet_envs_gymnasium  # noqa: F401  (registers its ids)

    with c_output_silenced():  # its connect prints to the C stdout
        env = gym.make(ORIGINAL_ENV_IDS[task])
        env.reset(seed=0)
    return env


def pin_to_one_core() -> None:
    try:
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    except (AttributeError, OSError):
        pass


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=5000, help="steps per timing")
    parser.add_argument("--pixel-steps", type=int, default=2000, help="steps per timing of a pixel env")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--tasks", nargs="*", default=list(ifo_bench.TASKS))
    args = parser.parse_args(argv)
    pin_to_one_core()
    rows = []
    for task in args.tasks:
        envs = {
            "reference": (make_original(task), args.steps),
            "ifo-bench": (gym.make(ifo_bench.get_env_id(task)), args.steps),
            "ifo-bench pixels": (gym.make(ifo_bench.get_env_id(task, "pixels")), args.pixel_steps),
        }
        times: dict[str, list[float]] = {name: [] for name in envs}
        for repeat in range(args.repeats):
            for name, (env, steps) in envs.items():
                times[name].append(steps_per_second(env, steps, seed=repeat))
        med = {name: statistics.median(v) for name, v in times.items()}
        rows.append(
            (task, med["reference"], med["ifo-bench"], med["ifo-bench"] / med["reference"], med["ifo-bench pixels"])
        )
        for env, _ in envs.values():
            env.close()

    print("| task | pybullet-envs-gymnasium (steps/s) | ifo-bench (steps/s) | ratio | ifo-bench pixels (steps/s) |")
    print("|---|---:|---:|---:|---:|")
    for task, ref, ours, ratio, pix in rows:
        print(f"| {task} | {ref:,.0f} | {ours:,.0f} | {ratio:.2f}x | {pix:,.0f} |")
    print(f"\nmedian of {args.repeats} repeats; {args.steps} steps per low-dim timing, "
          f"{args.pixel_steps} per pixel timing; one core; random actions, resets included")


if __name__ == "__main__":
    main()
