"""What the process boundary costs (issue 26): a reference agent trained for the same env
steps with its code in the harness's process (a ``TrainContext`` made by hand, whose env
calls are direct calls) and across the boundary (its own process, every env call a message
pair, as ``ifo-bench evaluate`` runs it), interleaved, on one core each. The table reports
median training wall times and their ratio.

    python benchmarks/boundary_overhead.py                                     # gaifo, Hopper
    python benchmarks/boundary_overhead.py --task InvertedPendulumSwingup --obs pixels --steps 10000
"""

from __future__ import annotations

import argparse
import logging
import statistics
import sys
import time

from rich.console import Console
from rich.table import Table

import ifo_bench
from ifo_bench.agent import TrainContext, resolve_agent
from ifo_bench.demos import load_demos
from ifo_bench.envs.registration import obs_type_of, task_of
from ifo_bench.harness.core import Harness, stripped
from ifo_bench.harness.server import AgentProcess


def in_process(agent_spec: str, env_id: str, steps: int, seed: int) -> float:
    context = TrainContext(env_id=env_id, task=task_of(env_id), obs_type=obs_type_of(env_id),
                           demos=load_demos(env_id, n=10), seed=seed, budget=steps, logger=logging.getLogger("bench"))
    agent = resolve_agent(agent_spec)
    start = time.perf_counter()
    agent.train(context)
    return time.perf_counter() - start


def across(agent_spec: str, env_id: str, steps: int, seed: int) -> float:
    harness = Harness(env_id, steps)
    setup = {"env_id": env_id, "task": task_of(env_id), "obs_type": obs_type_of(env_id), "seed": seed, "budget": steps,
             "expert_actions": False, "demos": [stripped(d, False) for d in load_demos(env_id, n=10)],
             "logger": "bench", "sys_path": list(sys.path), "sandboxed": True, "writable": []}
    start = time.perf_counter()
    process = AgentProcess(agent_spec, setup)
    try:
        process.serve_training(harness)
        return time.perf_counter() - start
    finally:
        process.end()
        harness.close_all()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--agent", default="gaifo")
    parser.add_argument("--task", default="Hopper")
    parser.add_argument("--obs", default="state", choices=["state", "pixels"])
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    env_id = ifo_bench.get_env_id(args.task, args.obs)
    times = {"in the harness's process": [], "across the boundary": []}
    for repeat in range(args.repeats):
        times["in the harness's process"].append(in_process(args.agent, env_id, args.steps, repeat))
        times["across the boundary"].append(across(args.agent, env_id, args.steps, repeat))
    table = Table(title=f"{args.agent} on {env_id}, {args.steps:,} env steps, median of {args.repeats} "
                        "(across: the agent process's start and the demos' transfer included)")
    for column in ("agent code", "training wall time (s)", "env steps/s", "ratio"):
        table.add_column(column, justify="right")
    base = statistics.median(times["in the harness's process"])
    for name, values in times.items():
        median = statistics.median(values)
        table.add_row(name, f"{median:.2f}", f"{args.steps / median:,.0f}", f"{median / base:.3f}")
    Console().print(table)


if __name__ == "__main__":
    main()
