"""Which of its policy iterates the core returns at the end of the budget.

The walkers' GAIfO and GAIL runs often learn and then lose part of it in the last iterations
(issue 29: training scores that alternate between 0.98 and 0.4 at the end). Besides the
final iterate (the paper's, the default), the core can return

- ``"tail_average"``: the uniform average of the policy's parameters over the iterates of
  the budget's last ``tail_fraction`` (the observation statistics stay the final ones:
  they barely move that late), iterate averaging as in Polyak & Juditsky (1992);
- ``"best_ranked"``: the iterate of the last ``tail_fraction`` that the reward model ranks
  closest to the expert, by the ``imitation_gap`` it reports for each batch (GAIfO/GAIL
  with ``adversarial.holdout_fraction > 0``: D's mean score of the batch minus its mean
  score of expert transitions it never trains on), averaged over ``rank_window``
  consecutive iterations. The task's reward is never looked at.
"""

from __future__ import annotations

import copy

import torch

from ifo_bench_agents.networks import GaussianPolicy

RETURNED_POLICIES = ("final", "tail_average", "best_ranked")


class IterateChoice:
    """Follows the policy's iterates and gives the one ``returned_policy`` names."""

    def __init__(self, returned_policy: str, tail_fraction: float, rank_window: int, budget: int):
        self.returned_policy, self.rank_window = returned_policy, rank_window
        self.tail_start = (1.0 - tail_fraction) * budget  # env steps from which iterates count
        self.sum: list[torch.Tensor] | None = None  # tail_average: the parameters' running sum
        self.count = 0
        self.recent: list[float] = []  # best_ranked: the last rank_window gaps
        self.best_gap = float("inf")
        self.best: dict | None = None  # best_ranked: the best iterate's state
        self.best_steps = 0  # ... and the env steps used when it collected its batch

    def observe_collector(self, policy: GaussianPolicy, steps_used: int, logs: dict[str, float]) -> None:
        """After the reward model's update on a batch, before the policy's: ``policy`` is the
        iterate that collected the batch, ``logs`` the reward model's (``imitation_gap``)."""
        if self.returned_policy != "best_ranked":
            return
        if "imitation_gap" not in logs:
            raise ValueError("returned_policy = 'best_ranked' needs a reward model that reports an imitation_gap "
                             "(GAIfO or GAIL with adversarial.holdout_fraction > 0)")
        self.recent = (self.recent + [logs["imitation_gap"]])[-self.rank_window:]
        if steps_used < self.tail_start:
            return
        gap = sum(self.recent) / len(self.recent)
        if gap < self.best_gap:
            self.best_gap, self.best, self.best_steps = gap, copy.deepcopy(policy.state_dict()), steps_used

    def observe_update(self, policy: GaussianPolicy, steps_used: int) -> None:
        """After the policy's update: ``policy`` is the new iterate."""
        if self.returned_policy != "tail_average" or steps_used < self.tail_start:
            return
        params = [p.detach().clone() for p in policy.parameters()]
        self.sum = params if self.sum is None else [s + p for s, p in zip(self.sum, params, strict=True)]
        self.count += 1

    def describe(self) -> str:
        """Which iterate :meth:`returned` gives, for the run's log."""
        if self.returned_policy == "tail_average":
            return f"the average of the last {self.count} iterates"
        if self.returned_policy == "best_ranked" and self.best is not None:
            return f"the iterate at {self.best_steps:,} env steps (imitation gap {self.best_gap:.3f})"
        return "the final iterate"

    def returned(self, policy: GaussianPolicy) -> GaussianPolicy:
        """The iterate to return (``policy``, the final one, unless another was chosen)."""
        if self.returned_policy == "tail_average" and self.sum is not None:
            with torch.no_grad():
                for p, total in zip(policy.parameters(), self.sum, strict=True):
                    p.copy_(total / self.count)
        elif self.returned_policy == "best_ranked" and self.best is not None:
            policy.load_state_dict(self.best)
        return policy

    def state_dict(self) -> dict:
        return {"sum": self.sum, "count": self.count, "recent": list(self.recent), "best_gap": self.best_gap,
                "best": self.best, "best_steps": self.best_steps}

    def load_state_dict(self, state: dict) -> None:
        self.sum, self.count, self.recent = state["sum"], state["count"], list(state["recent"])
        self.best_gap, self.best, self.best_steps = state["best_gap"], state["best"], state["best_steps"]
