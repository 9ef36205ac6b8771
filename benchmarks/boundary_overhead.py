"""What the process boundary costs (docs/protocol.md, "Observation only"): a reference agent trained for the same env
steps with its code in the harness's process (a ``TrainContext`` made by hand, whose env
calls are direct calls) and across the boundary (its own process, every env call a message
pair, as ``ifo-bench evaluate`` runs it), interleaved. Each measurement runs in a fresh
Python process and is timed from before the agent is resolved (so both pay for importing
its code, torch included) to the end of ``train``; across the boundary that includes the
agent process's start and the demos' transfer. The table reports medians and their ratio.

    python benchmarks/boundary_overhead.py                                     # gaifo, Hopper
    python benchmarks/boundary_overhead.py --task InvertedPendulumSwingup --obs pixels --steps 10000
"""

from __future__ import annotations

import argparse
import json
import logging
import statistics
import subprocess
import sys
import time

from rich.console import Console
from rich.table import Table

import ifo_bench
from ifo_bench.demos import load_demos
from ifo_bench.envs.registration import obs_type_of, task_of

MODES = {"in": "in the harness's process", "across": "across the boundary"}


def in_process(agent_spec: str, env_id: str, steps: int, seed: int) -> float:
    from ifo_bench.agent import TrainContext, resolve_agent

    start = time.perf_counter()
    agent = resolve_agent(agent_spec)
    context = TrainContext(env_id=env_id, demos=load_demos(env_id, n_demos=10), seed=seed, budget=steps,
                           logger=logging.getLogger("bench"))
    agent.train(context)
    return time.perf_counter() - start


def across(agent_spec: str, env_id: str, steps: int, seed: int) -> float:
    from ifo_bench.harness.core import Harness, stripped
    from ifo_bench.harness.server import AgentProcess

    start = time.perf_counter()
    process = AgentProcess(agent_spec, seed=seed)
    harness = Harness(env_id, steps)
    try:
        info = process.describe()
        process.start_training({"env_id": env_id, "task": task_of(env_id), "obs_type": obs_type_of(env_id),
                                "budget": steps, "expert_actions": info.uses_expert_actions, "logger": "bench",
                                "demos": [stripped(d, False) for d in load_demos(env_id, n_demos=10)]})
        process.serve_training(harness)
        return time.perf_counter() - start
    finally:
        process.end()
        harness.close_all()


def measure(mode: str, agent_spec: str, env_id: str, steps: int, seed: int) -> float:
    """One measurement, in a fresh Python process."""
    command = [
        sys.executable,
        __file__,
        "--one",
        mode,
        "--agent",
        agent_spec,
        "--env-id",
        env_id,
        "--steps",
        str(steps),
        "--seed",
        str(seed),
    ]
    done = subprocess.run(command, capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])["train_s"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--agent", default="gaifo")
    parser.add_argument("--task", default="Hopper")
    parser.add_argument("--obs", default="state", choices=["state", "pixels"])
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--one", choices=sorted(MODES), help=argparse.SUPPRESS)  # a single measurement (internal)
    parser.add_argument("--env-id", help=argparse.SUPPRESS)
    parser.add_argument("--seed", type=int, default=0, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:
        run = in_process if args.one == "in" else across
        print(json.dumps({"train_s": run(args.agent, args.env_id, args.steps, args.seed)}))
        return
    env_id = ifo_bench.get_env_id(args.task, args.obs)
    times: dict[str, list[float]] = {mode: [] for mode in MODES}
    for repeat in range(args.repeats):
        for mode in MODES:
            times[mode].append(measure(mode, args.agent, env_id, args.steps, repeat))
    table = Table(title=f"{args.agent} on {env_id}, {args.steps:,} env steps, median of {args.repeats} "
                        "(fresh processes; from resolving the agent to the end of train)")
    for column in ("agent code", "wall time (s)", "env steps/s", "ratio", "per env step (µs)"):
        table.add_column(column, justify="right")
    base = statistics.median(times["in"])
    for mode, values in times.items():
        median = statistics.median(values)
        table.add_row(MODES[mode], f"{median:.2f}", f"{args.steps / median:,.0f}", f"{median / base:.3f}",
                      f"{1e6 * (median - base) / args.steps:+.0f}" if mode == "across" else "")
    Console().print(table)
    print("all (s):", json.dumps({MODES[m]: [round(v, 2) for v in vs] for m, vs in times.items()}))


if __name__ == "__main__":
    main()
