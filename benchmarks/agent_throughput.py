"""Training throughput of the reference agents: env steps per second, and where the time
goes (simulation, policy sampling, policy and value updates, discriminator / inverse model /
embedding), next to raw env stepping measured in the same run; on a pixel task also the
low-dim env's raw rate, so that rendering's share of the pixel env's stepping shows, and
the peak resident memory of each agent's run.

Each agent trains for ``--steps`` env steps, repeated ``--repeats`` times, interleaved, on
one core; the table reports medians. Agents imitate the task's first 10 frozen demos (GAIL
with their actions).

    python benchmarks/agent_throughput.py                                   # Hopper, low-dim
    python benchmarks/agent_throughput.py --agents gaifo bco --steps 20000 --repeats 3
    python benchmarks/agent_throughput.py --task InvertedPendulumSwingup --obs pixels --agents gaifo --steps 20000

An agent named ``NAME@SECTION.KEY=VALUE[@...]`` runs with those config options over the task's
files (as ``scripts/tune.py``'s ``--set``), so that an option's cost is measured beside the
agent without it in the same run::

    python benchmarks/agent_throughput.py --agents dacfo@sac.learning_starts=1000 \
        dacfo@sac.learning_starts=1000@idm.weight=0.1 --steps 5000 --repeats 1
"""

from __future__ import annotations

import argparse
import logging
import multiprocessing
import resource
import statistics
import time

from rich.console import Console
from rich.table import Table

import ifo_bench
from env_speed import pin_to_one_core, steps_per_second  # the env benchmark's timing loop (benchmarks/ is on sys.path)
from ifo_bench.agent import Agent, TrainContext, resolve_agent
from ifo_bench.config_options import parse_options
from ifo_bench.demos import load_demos
from ifo_bench_agents.config import overridden


def split_spec(spec: str) -> tuple[str, dict[str, dict]]:
    """``"dacfo@idm.weight=0.1@sac.gradient_steps=4"`` -> the agent's name and its config options."""
    name, *settings = spec.split("@")
    return name, parse_options(settings)


def fresh_run(name: str, env_id: str, steps: int, n_demos: int) -> tuple[Agent, TrainContext]:
    """A new agent ``name`` and a context of ``steps`` env steps on ``env_id``'s first demos."""
    context = TrainContext(env_id=env_id, demos=load_demos(env_id, n_demos=n_demos), seed=0,
                           budget=steps, logger=logging.getLogger("benchmark"), expert_actions=True)
    return resolve_agent(name), context


def train(agent: Agent, context: TrainContext) -> TrainContext:
    """Train ``agent`` in ``context`` (the timed part); returns the context."""
    agent.train(context)
    return context


def time_agent(name: str, env_id: str, steps: int, n_demos: int) -> dict[str, float]:
    """One training run of ``name`` (with any ``@`` options) for ``steps`` env steps, in this process."""
    name, options = split_spec(name)
    with overridden(options):
        agent, context = fresh_run(name, env_id, steps, n_demos)
        start = time.perf_counter()
        train(agent, context)
        seconds = time.perf_counter() - start
    split = {k[len("time_"):-2]: v for k, v in context.progress[-1].items() if k.startswith("time_")}
    return {"steps_per_s": context.steps_used / seconds, "seconds": seconds,
            **{f"{k}_share": v / seconds for k, v in split.items()}}


def _run_in_child(queue, name, env_id, steps, n_demos) -> None:
    result = time_agent(name, env_id, steps, n_demos)
    result["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    queue.put(result)


def time_agent_isolated(name: str, env_id: str, steps: int, n_demos: int) -> dict[str, float]:
    """:func:`time_agent` in a fresh process, so that its peak memory is its own."""
    context = multiprocessing.get_context("fork")
    queue = context.Queue()
    child = context.Process(target=_run_in_child, args=(queue, name, env_id, steps, n_demos))
    child.start()
    result = queue.get()
    child.join()
    return result


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--agents", nargs="*", default=["gaifo", "gail", "tcn", "bco", "bco-alpha"])
    parser.add_argument("--task", default="Hopper", choices=list(ifo_bench.TASKS))
    parser.add_argument("--obs", default="state", choices=["state", "pixels"])
    parser.add_argument("--steps", type=int, default=50_000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--demos", type=int, default=10)
    args = parser.parse_args(argv)
    env_id = ifo_bench.get_env_id(args.task, args.obs)
    for spec in args.agents:
        try:
            split_spec(spec)
        except ValueError as exc:
            parser.error(f"{spec}: {exc}")
    pin_to_one_core()
    raw_rows = ["raw env"] + (["raw low-dim env (no rendering)"] if args.obs == "pixels" else [])
    samples: dict[str, list[dict]] = {name: [] for name in [*raw_rows, *args.agents]}
    for _ in range(args.repeats):
        samples["raw env"].append({"steps_per_s": steps_per_second(ifo_bench.make(env_id), args.steps, seed=0)})
        if args.obs == "pixels":
            low_dim = ifo_bench.make(ifo_bench.get_env_id(args.task))
            samples[raw_rows[1]].append({"steps_per_s": steps_per_second(low_dim, args.steps, seed=0)})
        for name in args.agents:
            samples[name].append(time_agent_isolated(name, env_id, args.steps, args.demos))
    raw = statistics.median(s["steps_per_s"] for s in samples["raw env"])
    phases = sorted({k for runs in samples.values() for s in runs for k in s if k.endswith("_share")})
    table = Table(title=f"{env_id} training throughput, {args.steps:,} env steps, median of {args.repeats}; "
                        "time shares by phase")
    for column in ["agent", "env steps/s", "x raw env", *[p[: -len("_share")] for p in phases], "peak memory (MB)"]:
        table.add_column(column, justify="left" if column == "agent" else "right", no_wrap=True)
    for name, runs in samples.items():
        rate = statistics.median(s["steps_per_s"] for s in runs)
        shares = [f"{100 * statistics.median(s[p] for s in runs):.0f}%" if p in runs[0] else "" for p in phases]
        memory = f"{max(s['peak_rss_mb'] for s in runs):,.0f}" if "peak_rss_mb" in runs[0] else ""
        table.add_row(name, f"{rate:,.0f}", f"{rate / raw:.2f}", *shares, memory)
    Console(width=220).print(table)


if __name__ == "__main__":
    main()
