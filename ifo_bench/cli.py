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


def cmd_demos_verify(args: argparse.Namespace) -> int:
    from ifo_bench.demos import DemoIntegrityError, read_manifest, verify_task

    table = Table(title="ifo-bench demos")
    for column in ("task", "episodes", "mean return", "sha256", "status"):
        table.add_column(column, no_wrap=True)
    failures = 0
    for task in args.task or list(ifo_bench.TASKS):
        try:
            arrays = verify_task(task)
            manifest = read_manifest(task)
            (digest,) = manifest["files"].values()
            row = [task, str(len(arrays["episode_lengths"])), f"{np.mean(manifest['returns']):.1f}", digest[:16], "ok"]
        except DemoIntegrityError as exc:
            failures += 1
            row = [task, "-", "-", "-", "FAILED"]
            console.print(f"[red]{task}: {exc}[/red]")
        table.add_row(*row)
    console.print(table)
    return 1 if failures else 0


def cmd_demos_regenerate(args: argparse.Namespace) -> int:
    import tempfile
    from pathlib import Path

    from ifo_bench.demos import DEMO_DIR, N_DEMOS, regenerate, write_demos

    status = 0
    for task in args.task:
        episodes = args.episodes or N_DEMOS
        if args.write:
            manifest = write_demos(task, episodes, DEMO_DIR)
            console.print(f"{task}: wrote {episodes} episodes, sha256 {next(iter(manifest['files'].values()))}")
            continue
        out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="ifo-bench-demos-"))
        same, message = regenerate(task, episodes, out)
        console.print(("[green]" if same else "[red]") + message + f"[/] (written to {out})")
        status |= 0 if same else 1
    return status


def cmd_references(args: argparse.Namespace) -> int:
    from ifo_bench.references import compute_references, load_references

    table = compute_references(args.task, args.which) if args.action == "compute" else load_references()
    out = Table(title="ifo-bench reference returns")
    for column in ("task", "random", "expert", "episodes", "command"):
        out.add_column(column, no_wrap=column != "command")
    for task in ifo_bench.TASKS:
        refs = table.get(task, {})
        cell = lambda kind: f"{refs[kind]['mean']:.1f} ± {refs[kind]['std']:.1f}" if kind in refs else "-"
        commands = "; ".join(refs[k]["command"] for k in ("random", "expert") if k in refs)
        episodes = "/".join(str(refs[k]["episodes"]) for k in ("random", "expert") if k in refs) or "-"
        out.add_row(task, cell("random"), cell("expert"), episodes, commands)
    console.print(out)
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

    demos = sub.add_parser("demos", help="check or rebuild the frozen demonstrations")
    demos_sub = demos.add_subparsers(dest="demos_command", metavar="ACTION", required=True)
    verify = demos_sub.add_parser("verify", help="check every demo file against its manifest (sha256)")
    verify.add_argument("--task", nargs="+", choices=list(ifo_bench.TASKS))
    verify.set_defaults(func=cmd_demos_verify)
    regen = demos_sub.add_parser(
        "regenerate",
        help="re-roll the frozen expert with the recorded seeds and compare with the shipped demos",
    )
    regen.add_argument("--task", nargs="+", required=True, choices=list(ifo_bench.TASKS))
    regen.add_argument("--episodes", type=int, help="how many of the recorded seeds (default: all 50)")
    regen.add_argument("--out", help="folder for the new files (default: a temporary folder)")
    regen.add_argument("--write", action="store_true", help="overwrite the shipped files instead of comparing")
    regen.set_defaults(func=cmd_demos_regenerate)

    refs = sub.add_parser("references", help="show or recompute the random and expert reference returns")
    refs.add_argument("action", choices=["show", "compute"])
    refs.add_argument("--task", nargs="+", default=list(ifo_bench.TASKS), choices=list(ifo_bench.TASKS))
    refs.add_argument("--which", nargs="+", default=["random", "expert"], choices=["random", "expert"])
    refs.set_defaults(func=cmd_references)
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
