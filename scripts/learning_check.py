"""A quick learning check: an agent trained on a task for fewer env steps than the task's
budget, with a tuning seed, printing its learning curve (training episodes' true returns and
the agent's own logs). For a first look at a new agent or option; settings are still chosen
on full tuning runs (``scripts/tune.py``)::

    python scripts/learning_check.py dacfo --task InvertedDoublePendulum --seed 100 --steps 40000
"""

from __future__ import annotations

import argparse
import logging
import time

from rich.console import Console
from rich.table import Table

from ifo_bench.agent import TrainContext, resolve_agent
from ifo_bench.config_options import command_line_options
from ifo_bench.demos import load_demos
from ifo_bench.envs.registration import get_env_id
from ifo_bench.protocol import TUNING_SEEDS
from ifo_bench_agents.config import overridden


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("agent", help="a registered agent name or module:Class")
    parser.add_argument("--task", required=True, help="a low-dim task, e.g. InvertedDoublePendulum")
    parser.add_argument("--seed", type=int, required=True, choices=TUNING_SEEDS, help="a tuning seed")
    parser.add_argument("--steps", type=int, required=True, help="env steps to train for")
    parser.add_argument("--demos", type=int, default=10, help="demos to imitate (default 10)")
    parser.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                        help="a config option over the task's shipped file (repeatable)")
    parser.add_argument("--columns", nargs="+", default=["train_return", "learned_reward", "d_expert", "d_imitator"],
                        help="curve columns to print besides env_steps")
    args = parser.parse_args(argv)
    env_id = get_env_id(args.task)
    agent = resolve_agent(args.agent)
    context = TrainContext(env_id=env_id, demos=load_demos(env_id, n_demos=args.demos), seed=args.seed,
                           budget=args.steps, logger=logging.getLogger("learning_check"),
                           expert_actions=getattr(agent, "uses_expert_actions", False))
    start = time.perf_counter()
    with overridden(command_line_options(args.set)):
        agent.train(context)
    seconds = time.perf_counter() - start
    title = f"{args.agent} on {env_id}, seed {args.seed}: {context.steps_used:,} env steps in {seconds:.0f} s"
    table = Table(title=title)
    table.add_column("env_steps", justify="right")
    for column in args.columns:
        table.add_column(column, justify="right")
    for point in context.progress:
        table.add_row(f"{point['env_steps']:,.0f}", *(f"{point[c]:.3f}" if c in point else "-" for c in args.columns))
    Console().print(table)


if __name__ == "__main__":
    main()
