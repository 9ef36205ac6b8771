"""Training throughput of the reference agents on Hopper: env steps per second, and where
the time goes (simulation, policy sampling and updates, discriminator / inverse model /
embedding), next to raw env stepping measured in the same run.

Each agent trains for ``--steps`` env steps (default 50,000: ten TRPO iterations of the
shared core), repeated ``--repeats`` times, interleaved, on one core; the table reports
medians. Agents imitate Hopper's frozen demos (10; GAIL with their actions).

    python benchmarks/agent_throughput.py
    python benchmarks/agent_throughput.py --agents gaifo bco --steps 20000 --repeats 3
"""

from __future__ import annotations

import argparse
import logging
import os
import statistics
import sys
import time

from rich.console import Console
from rich.table import Table

import ifo_bench
from ifo_bench.agent import TrainContext, resolve_agent
from ifo_bench.demos import Trajectory, load_demos

sys.path.insert(0, os.path.dirname(__file__))
from env_speed import steps_per_second  # noqa: E402  (the same timing loop as the env benchmark)

ENV_ID = "IfO/Hopper-v0"


def time_agent(name: str, steps: int, demos: list[Trajectory]) -> dict[str, float]:
    agent = resolve_agent(name)
    context = TrainContext(env_id=ENV_ID, task="Hopper", obs_type="state", demos=demos, seed=0, budget=steps,
                           logger=logging.getLogger("benchmark"), _expert_actions=True)
    start = time.perf_counter()
    agent.train(context)
    seconds = time.perf_counter() - start
    split = {k[len("time_"):-2]: v for k, v in context.progress[-1].items() if k.startswith("time_")}
    return {"steps_per_s": context.steps_used / seconds, "seconds": seconds, **{f"{k}_share": v / seconds for k, v in split.items()}}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--agents", nargs="*", default=["gaifo", "gail", "tcn", "bco", "bco-alpha"])
    parser.add_argument("--steps", type=int, default=50_000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    try:
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # one core
    except (AttributeError, OSError):
        pass
    demos = load_demos(ENV_ID, n=10)
    samples: dict[str, list[dict]] = {name: [] for name in ["raw env", *args.agents]}
    for _ in range(args.repeats):
        samples["raw env"].append({"steps_per_s": steps_per_second(ifo_bench.make(ENV_ID), args.steps, seed=0)})
        for name in args.agents:
            samples[name].append(time_agent(name, args.steps, demos))
    raw = statistics.median(s["steps_per_s"] for s in samples["raw env"])
    phases = sorted({k for runs in samples.values() for s in runs for k in s if k.endswith("_share")})
    table = Table(title=f"Hopper training throughput, {args.steps:,} env steps, median of {args.repeats}; "
                        "time shares by phase")
    for column in ["agent", "env steps/s", "x raw env", *[p[: -len("_share")] for p in phases]]:
        table.add_column(column, justify="left" if column == "agent" else "right", no_wrap=True)
    for name, runs in samples.items():
        rate = statistics.median(s["steps_per_s"] for s in runs)
        shares = [f"{100 * statistics.median(s[p] for s in runs):.0f}%" if p in runs[0] else "" for p in phases]
        table.add_row(name, f"{rate:,.0f}", f"{rate / raw:.2f}", *shares)
    Console(width=200).print(table)


if __name__ == "__main__":
    main()
