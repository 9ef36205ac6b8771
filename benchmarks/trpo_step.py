"""One TRPO step of the on-policy core on a low-dim task, by how its Fisher-vector products are
computed: the double backward of the KL (2.0's, ``rl.fisher_product = "autograd"``) or the
Gaussian's analytic ``J^T M J`` (the pixel tasks'), on the whole batch or on a share of it
(``rl.fisher_subsample``; OpenAI baselines' TRPO uses every 5th sample). Results-altering
options (the same matrix up to rounding, or an estimate of it from fewer samples): candidates
for version 2.1's speed, to be chosen on tuning seeds, not here.

The step is ``PolicyOptimizer._trpo_step`` on one iteration's batch (``steps_per_iteration``
rows of random observations, actions and advantages) with the task's policy network and
``cg_iters``; the settings alternate, ``--repeats`` times each, on one core; medians.

    python benchmarks/trpo_step.py --task Hopper --repeats 5
"""

from __future__ import annotations

import copy
import dataclasses
import statistics
import time

import torch
from rich.console import Console
from rich.table import Table

from core_setup import core_setup, task_and_repeats  # benchmarks/ is on sys.path when a benchmark runs
from ifo_bench_agents.policy_optimization import PolicyOptimizer

SETTINGS = (("autograd", 1.0), ("analytic", 1.0), ("autograd", 0.2), ("analytic", 0.2))


def main(argv: list[str] | None = None) -> None:
    args = task_and_repeats(__doc__, argv, repeats=5)
    config, obs_dim, act_dim = core_setup(args.task)
    n = config.steps_per_iteration
    obs, actions, adv = torch.randn(n, obs_dim), 0.3 * torch.randn(n, act_dim), torch.randn(n)
    optimizers = {(product, share): PolicyOptimizer(obs_dim, act_dim, dataclasses.replace(
        config, fisher_product=product, fisher_subsample=share)) for product, share in SETTINGS}
    seconds: dict[tuple[str, float], list[float]] = {key: [] for key in SETTINGS}
    for _ in range(args.repeats):
        for key, optimizer in optimizers.items():
            fresh = copy.deepcopy(optimizer)  # each step from the same starting policy
            start = time.perf_counter()
            fresh._trpo_step(obs, actions, adv, torch.Generator().manual_seed(0), config.max_kl)
            seconds[key].append(time.perf_counter() - start)
    table = Table(title=f"A TRPO step on {args.task}: {n:,} rows, policy {list(config.policy_hidden)}, "
                        f"{config.cg_iters} conjugate-gradient iterations (medians of {args.repeats})")
    for column in ("Fisher-vector product", "share of the batch", "ms a step", "speed-up"):
        table.add_column(column, justify="left" if column == "Fisher-vector product" else "right")
    baseline = statistics.median(seconds[SETTINGS[0]])
    for (product, share), values in seconds.items():
        median = statistics.median(values)
        table.add_row(product, f"{share:g}", f"{1000 * median:.0f}", f"{baseline / median:.2f}×")
    Console().print(table)


if __name__ == "__main__":
    main()
