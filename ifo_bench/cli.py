"""The ``ifo-bench`` command line."""

from __future__ import annotations

import argparse
import sys
import time

import gymnasium as gym
import numpy as np
from rich.console import Console
from rich.table import Table

import ifo_bench

# Wide enough for the tables when output goes to a file or a pipe.
console = Console(width=None if sys.stdout.isatty() else 140)


def _random_episode(env: gym.Env, seed: int) -> tuple[int, float, float]:
    """One episode of uniform random actions: (length, return, steps per second)."""
    env.action_space.seed(seed)
    env.reset(seed=seed)
    length, total, start = 0, 0.0, time.perf_counter()
    done = False
    while not done:
        _, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        length, total = length + 1, total + float(reward)
        done = terminated or truncated
    return length, total, length / (time.perf_counter() - start)


def cmd_tasks(args: argparse.Namespace) -> int:
    table = Table(title="ifo-bench tasks")
    table.add_column("id", no_wrap=True)
    table.add_column("observation", no_wrap=True)
    table.add_column("action", no_wrap=True)
    if args.rollout:
        for column in ("length", "return", "steps/s"):
            table.add_column(column, justify="right", no_wrap=True)
    for env_id in ifo_bench.ENV_IDS:
        env = ifo_bench.make(env_id)
        space = env.observation_space
        row = [env_id, f"{space.dtype} {space.shape}", f"float32 ({env.action_space.shape[0]},)"]
        if args.rollout:
            length, total, rate = _random_episode(env, args.seed)
            row += [str(length), f"{total:.1f}", f"{rate:,.0f}"]
        table.add_row(*row)
        env.close()
    console.print(table)
    if args.rollout:
        console.print(f"one episode of uniform random actions per env (seed {args.seed}); episodes end at 1000 steps")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ifo-bench",
        description="ifo-bench: the benchmark for imitation from observation (GAIfO, Torabi et al., ICML 2019).",
    )
    parser.add_argument("--version", action="version", version=f"ifo-bench {ifo_bench.__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    tasks = sub.add_parser("tasks", help="list the registered tasks; --rollout runs a random episode in each")
    tasks.add_argument("--rollout", action="store_true", help="run one seeded random-policy episode per env")
    tasks.add_argument("--seed", type=int, default=0)
    tasks.set_defaults(func=cmd_tasks)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    return args.func(args)


if __name__ == "__main__":
    raise SystemExit(main())
