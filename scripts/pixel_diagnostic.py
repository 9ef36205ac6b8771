"""A short diagnostic run of an agent on a pixel task, printing its learning curve with the
discriminator's scores: for a first look at pixel settings on a tuning seed, not a
protocol run (its budget is the one given, and nothing is written).

    python scripts/pixel_diagnostic.py gaifo --task InvertedPendulumSwingup --steps 60000 --seed 100 \\
        --set rl.entropy_coef=0.0
"""

from __future__ import annotations

import argparse
import logging

import ifo_bench
from ifo_bench.agent import TrainContext, resolve_agent
from ifo_bench.config_options import command_line_options
from ifo_bench.protocol import TUNING_SEEDS
from ifo_bench_agents.config import overridden

SHOWN = ("d_imitator_before", "d_expert_before", "learned_reward", "kl", "surrogate_gain", "value_loss", "policy_std")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("agent", help="a registered agent name or module:Class")
    parser.add_argument("--task", required=True, choices=list(ifo_bench.TASKS))
    parser.add_argument("--steps", type=int, default=60_000, help="env-step budget of the run")
    parser.add_argument("--seed", type=int, default=100, choices=TUNING_SEEDS, help="a tuning seed")
    parser.add_argument("--demos", type=int, default=10)
    parser.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                        help="a config option over the task's shipped file (repeatable)")
    args = parser.parse_args(argv)
    env_id = ifo_bench.get_env_id(args.task, "pixels")
    agent = resolve_agent(args.agent)
    context = TrainContext(
        env_id=env_id,
        demos=ifo_bench.load_demos(env_id, n_demos=args.demos),
        seed=args.seed,
        budget=args.steps,
        logger=logging.getLogger("diagnostic"),
        expert_actions=bool(getattr(agent, "uses_expert_actions", False)),
    )
    with overridden(command_line_options(args.set)):
        agent.train(context)
    for point in context.progress:
        shown = {k: round(v, 3) for k, v in point.items() if k in SHOWN}
        print(point["env_steps"], round(point.get("train_return", float("nan")), 1), shown)


if __name__ == "__main__":
    main()
