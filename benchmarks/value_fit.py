"""The on-policy core's value fit, its written-out backward pass against autograd's, in one process.

One fit is what ``PolicyOptimizer.update`` runs after each TRPO step: the task's
``value_epochs`` over one iteration's batch (``steps_per_iteration`` rows, random
observations and returns) in minibatches of ``minibatch_size``, with the task's value
network. The two ways alternate, ``--repeats`` times each, on one core; the table gives
medians and their ratio. Both give the same parameters bit for bit (checked here too, and
in ``tests/test_mlp_gradients.py``).

    python benchmarks/value_fit.py --task Hopper --repeats 7
"""

from __future__ import annotations

import copy
import statistics
import time
from unittest import mock

import torch
from rich.console import Console
from rich.table import Table

from core_setup import core_setup, task_and_repeats  # benchmarks/ is on sys.path when a benchmark runs
from ifo_bench_agents import mlp_gradients
from ifo_bench_agents.policy_optimization import PolicyOptimizer


def timed_fit(optimizer: PolicyOptimizer, obs: torch.Tensor, returns: torch.Tensor,
              written_out: bool) -> tuple[float, list[torch.Tensor]]:
    """Seconds of one value fit on a copy of ``optimizer`` (autograd's backward unless
    ``written_out``), and the fitted parameters."""
    fresh = copy.deepcopy(optimizer)
    with mock.patch.object(mlp_gradients.SquaredErrorGradients, "of",
                           classmethod(lambda cls, net: cls(net) if written_out else None)):
        start = time.perf_counter()
        fresh._fit_value(obs, returns, torch.Generator().manual_seed(0))
        seconds = time.perf_counter() - start
    return seconds, [p.detach().clone() for p in fresh.value.parameters()]


def main(argv: list[str] | None = None) -> None:
    args = task_and_repeats(__doc__, argv, repeats=7)
    config, obs_dim, act_dim = core_setup(args.task)
    optimizer = PolicyOptimizer(obs_dim, act_dim, config)
    obs, returns = torch.randn(config.steps_per_iteration, obs_dim), 20 * torch.randn(config.steps_per_iteration)
    seconds: dict[bool, list[float]] = {False: [], True: []}
    fitted: dict[bool, list[torch.Tensor]] = {}
    for _ in range(args.repeats):
        for written_out in (False, True):
            took, fitted[written_out] = timed_fit(optimizer, obs, returns, written_out)
            seconds[written_out].append(took)
    same = all(torch.equal(a, b) for a, b in zip(fitted[False], fitted[True], strict=True))
    table = Table(title=f"Value fit on {args.task}: {config.value_epochs} epochs of {config.steps_per_iteration:,} "
                        f"rows in minibatches of {config.minibatch_size}, value net {list(config.value_hidden)} "
                        f"(medians of {args.repeats}; same parameters bit for bit: {'yes' if same else 'NO'})")
    for column in ("backward pass", "seconds a fit", "ms an Adam step", "speed-up"):
        table.add_column(column, justify="right" if column != "backward pass" else "left")
    steps = config.value_epochs * -(-config.steps_per_iteration // config.minibatch_size)
    baseline = statistics.median(seconds[False])
    for written_out, label in ((False, "autograd"), (True, "written out")):
        median = statistics.median(seconds[written_out])
        table.add_row(label, f"{median:.3f}", f"{1000 * median / steps:.2f}", f"{baseline / median:.2f}×")
    Console().print(table)


if __name__ == "__main__":
    main()
