"""A diagnostic, not an imitation agent: the shared core trained on the env's own reward.

It answers "can the policy optimizer of GAIfO, GAIL and TCN learn this task at all within
the protocol's budget?": an imitation agent on a learned reward cannot be expected to
beat what the same optimizer reaches on the true one. It reads the task reward, which no
IfO agent may, so it is not registered as a plug-in, it declares ``uses_env_reward`` (its
rows say so and ``ifo-bench submit`` refuses them) and its rows are kept in
``leaderboard/diagnostics.csv``. On a pixel task it is the paper's "TRPO on visual states"
line of Figure 4: the same core and policy CNN on the task's reward. Run it by path::

    ifo-bench evaluate ifo_bench_agents.reinforcement:EnvRewardRL --tasks Walker2D \
        --output results/diagnostics.csv

``EnvRewardPPO`` does the same with the options of ``[variants.ppo]`` (see the configs).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ifo_bench_agents.config import Configured
from ifo_bench_agents.policy_optimization import train_on_learned_reward
from ifo_bench_agents.sampling import Batch

if TYPE_CHECKING:
    from ifo_bench.agent import TrainContext
    from ifo_bench.rollout import Policy


class EnvReward:
    """The reward model that passes the env's reward through unchanged."""

    def update(self, batch: Batch) -> dict[str, float]:
        return {}

    def rewards(self, batch: Batch) -> np.ndarray:
        return batch.env_rewards

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, state: dict) -> None:
        pass


class EnvRewardRL(Configured):
    """The task's ``[rl]`` config (the paper's TRPO) on the env's own reward."""

    name = "rl-env-reward"
    version = "2.0"
    sections = ("rl",)
    variant: str | None = None
    uses_env_reward = True  # its rows are a reference line: ifo-bench submit refuses them

    def train(self, context: TrainContext) -> Policy:
        return train_on_learned_reward(context, EnvReward(), self.name, self.variant)


class EnvRewardPPO(EnvRewardRL):
    """:class:`EnvRewardRL` with the ``[rl]`` options of ``[variants.ppo]``."""

    name = "rl-env-reward-ppo"
    variant = "ppo"
