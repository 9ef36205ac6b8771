"""GAIfO and GAIL: a discriminator as the reward model of the shared core.

The two differ only in what the discriminator sees: GAIfO a state transition (s, s'),
GAIL a state-action pair (s, a). As in the paper, D is an MLP trained with Adam on the
cross-entropy loss that pushes expert data toward 0 and the imitator's toward 1, and the
policy's reward is -log D(x): high where the imitator looks like the expert. On a pixel
task GAIfO's transition is the 3 frames from t-1 to t+1 and D the paper's CNN
(:class:`~ifo_bench_agents.vision.TransitionCNN`); GAIL is not run on pixels (the paper
explains why: D would have to mix actions with images).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, cast

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from ifo_bench_agents.config import Configured, section, task_config
from ifo_bench_agents.networks import DeterministicPolicy, RunningNorm, mlp
from ifo_bench_agents.policy_optimization import train_on_learned_reward
from ifo_bench_agents.sampling import Batch
from ifo_bench_agents.vision import TransitionCNN, as_network_input, as_shape, is_pixels, scaled

if TYPE_CHECKING:
    from ifo_bench.agent import TrainContext
    from ifo_bench.rollout import Policy

#: What D sees of the imitator's batch: a function of it, ``[T * n, *in_shape]`` (GAIfO's
#: transitions, GAIL's state-action pairs).
Features = Callable[[Batch], np.ndarray]


@dataclass(frozen=True)
class DiscriminatorConfig:
    """Hyperparameters of the discriminator (each task's values: ``configs/<Task>.toml``)."""

    hidden: Sequence[int]
    activation: str
    learning_rate: float
    updates_per_iteration: int  # Adam steps per discriminator update
    batch_size: int  # expert and imitator samples per Adam step, each
    update_every: int = 1  # policy iterations per discriminator update (OpenAI baselines' GAIL: 3)
    # Options beyond the paper (off by default in the paper's setting):
    # standardize D's inputs with running statistics of the expert and imitator data that D
    # trains on (equal parts of each), as baselines' GAIL does
    normalize_inputs: bool = False
    gradient_penalty: float = 0.0  # weight of a zero-centred gradient penalty on expert inputs (R1)
    entropy_coef: float = 0.0  # bonus on the entropy of D's output (GAIL's implementation uses 1e-3)
    # The share of expert transitions D never trains on, in blocks of HOLDOUT_BLOCK consecutive
    # ones; D's score of them gives the imitation gap that rl.returned_policy = "best_ranked" ranks by
    holdout_fraction: float = 0.0

    def __post_init__(self):
        if not 0 <= self.holdout_fraction <= 0.5:
            raise ValueError(f"holdout_fraction must be in [0, 0.5], not {self.holdout_fraction}")


HOLDOUT_BLOCK = 50  # transitions: held-out blocks, not single transitions, so neighbours of a held-out one
# (nearly the same state) are not in D's training data


def split_holdout(expert: np.ndarray, fraction: float) -> tuple[np.ndarray, np.ndarray]:
    """``expert``'s rows split into (trained on, held out): every ``round(1 / fraction)``-th
    block of :data:`HOLDOUT_BLOCK` rows is held out (none for ``fraction = 0``), the same
    blocks on every seed."""
    if fraction == 0:
        return expert, expert[:0]
    period = max(2, round(1 / fraction))
    held = (np.arange(len(expert)) // HOLDOUT_BLOCK) % period == period - 1
    if not held.any():
        raise ValueError(f"holdout_fraction {fraction}: {len(expert)} expert transitions are too few to hold out "
                         f"a block of {HOLDOUT_BLOCK} in every {period}")
    return expert[~held], expert[held]


class Discriminator(nn.Module):
    """D(x) = sigmoid(logit(x)): near 0 for expert data, near 1 for the imitator's."""

    def __init__(self, in_shape: tuple[int, ...] | int, config: DiscriminatorConfig):
        super().__init__()
        in_shape = as_shape(in_shape)
        if is_pixels(in_shape):
            if config.normalize_inputs:
                raise ValueError("normalize_inputs is for low-dim inputs; frames are scaled to [0, 1] instead")
            self.norm = RunningNorm(1, enabled=False)
            self.net: nn.Module = TransitionCNN(in_shape)
        else:
            self.norm = RunningNorm(in_shape[0], clip=10.0, enabled=config.normalize_inputs)
            self.net = mlp(in_shape[0], 1, config.hidden, config.activation)

    def logits(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(self.norm(x)).squeeze(-1)


def discriminator_loss(model: Discriminator, expert: torch.Tensor, imitator: torch.Tensor,
                       config: DiscriminatorConfig) -> tuple[torch.Tensor, dict[str, float]]:
    """Cross-entropy with expert -> 0 and imitator -> 1, plus the configured options."""
    expert = (
        scaled(expert).clone().requires_grad_(config.gradient_penalty > 0)
    )  # frames: the penalty's inputs are floats
    expert_logits, imitator_logits = model.logits(expert), model.logits(imitator)
    loss = F.binary_cross_entropy_with_logits(expert_logits, torch.zeros_like(expert_logits)) + \
        F.binary_cross_entropy_with_logits(imitator_logits, torch.ones_like(imitator_logits))
    if config.gradient_penalty > 0:
        (grad,) = torch.autograd.grad(expert_logits.sum(), expert, create_graph=True)
        loss = loss + config.gradient_penalty * grad.pow(2).flatten(1).sum(1).mean()  # |grad|^2 of each input
    if config.entropy_coef > 0:
        logits = torch.cat([expert_logits, imitator_logits])
        entropy = F.binary_cross_entropy_with_logits(logits, torch.sigmoid(logits))
        loss = loss - config.entropy_coef * entropy
    with torch.no_grad():
        logs = {"d_loss": float(loss), "d_expert": float(torch.sigmoid(expert_logits).mean()),
                "d_imitator": float(torch.sigmoid(imitator_logits).mean())}
    return loss, logs


class AdversarialReward:
    """The reward model: one discriminator, its optimizer and its expert data."""

    def __init__(self, expert_inputs: np.ndarray, features: Features, config: DiscriminatorConfig, seed: int):
        self.features = features  # Batch -> [T * n, *in_shape] array
        self.config = config
        trained_on, held_out = split_holdout(expert_inputs, config.holdout_fraction)
        self.expert, self.held_out = as_network_input(trained_on), as_network_input(held_out)
        self.model = Discriminator(tuple(self.expert.shape[1:]), config)
        self.optimizer = torch.optim.Adam(self.model.net.parameters(), lr=config.learning_rate)
        self.generator = torch.Generator().manual_seed(seed + 2)
        self.iterations = 0

    def update(self, batch: Batch) -> dict[str, float]:
        """Update D on the fresh batch every ``update_every`` iterations; logs D's mean
        score of that batch (and of as many expert samples) before any update on it
        (``d_imitator_before`` near 1: D already tells the imitator apart), and with held-out
        expert data the ``imitation_gap``: the batch's mean score minus the held-out data's."""
        imitator = as_network_input(self.features(batch))
        expert = self.expert[torch.randint(len(self.expert), (len(imitator),), generator=self.generator)]
        # of frames, a strided tenth of the batch: the mean is as telling, at a tenth of the CNN's cost
        probe = slice(None, None, 10 if imitator.dtype == torch.uint8 else 1)
        with torch.no_grad():
            logs = {"d_imitator_before": float(torch.sigmoid(self.model.logits(imitator[probe])).mean()),
                    "d_expert_before": float(torch.sigmoid(self.model.logits(expert[probe])).mean())}
            if len(self.held_out):
                held_out = float(torch.sigmoid(self.model.logits(self.held_out[probe])).mean())
                logs["imitation_gap"] = logs["d_imitator_before"] - held_out
        self.iterations += 1
        if (self.iterations - 1) % self.config.update_every:
            return logs
        if self.config.normalize_inputs:
            self.model.norm.update(torch.cat([expert, imitator]).numpy())
        for _ in range(self.config.updates_per_iteration):
            e = torch.randint(len(self.expert), (self.config.batch_size,), generator=self.generator)
            i = torch.randint(len(imitator), (self.config.batch_size,), generator=self.generator)
            loss, step_logs = discriminator_loss(self.model, self.expert[e], imitator[i], self.config)
            self.optimizer.zero_grad()
            loss.backward()
            self.optimizer.step()
        return {**logs, **step_logs}

    def state_dict(self) -> dict:
        """D (with its input statistics), its optimizer, its generator and schedule counter;
        the expert data is rebuilt from the demos."""
        return {"model": self.model.state_dict(), "optimizer": self.optimizer.state_dict(),
                "generator": self.generator.get_state(), "iterations": self.iterations}

    def load_state_dict(self, state: dict) -> None:
        self.model.load_state_dict(state["model"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.generator.set_state(state["generator"])
        self.iterations = state["iterations"]

    @torch.no_grad()
    def rewards(self, batch: Batch) -> np.ndarray:
        logits = self.model.logits(as_network_input(self.features(batch)))
        return reward_of_logits(logits).numpy().reshape(batch.env_rewards.shape)


def reward_of_logits(logits: torch.Tensor) -> torch.Tensor:
    """The policy's reward ``-log D`` from D's logits (``D = sigmoid(logit)``, near 1 for the imitator)."""
    return F.softplus(-logits)  # -log sigmoid(logit), without forming D


def transition_features(obs: np.ndarray, next_obs: np.ndarray) -> np.ndarray:
    """What GAIfO's D sees of ``s -> s'``, for the demos and the imitator alike: the pair
    ``(s, s')`` of low-dim states, or of frame stacks the 3 frames t-1, t, t+1 (the last 3
    of the next stack: ``s'`` holds frames t-2 .. t+1)."""
    if obs.ndim == 4:
        return next_obs[:, 1:]
    return np.hstack([obs, next_obs])


def transitions(batch: Batch) -> np.ndarray:
    return transition_features(batch.flat("obs"), batch.flat("next_obs"))


def state_actions(batch: Batch) -> np.ndarray:
    return np.hstack([batch.flat("obs"), np.clip(batch.flat("actions"), -1.0, 1.0)])


def train_adversarial(context: TrainContext, expert_inputs: np.ndarray, features: Features, name: str,
                      variant: str | None = None) -> DeterministicPolicy:
    """The core on the reward of a discriminator between ``expert_inputs`` and ``features``
    of the imitator's batches (``[adversarial]``, with the variant's options)."""
    config = section(task_config(context.task, context.obs_type), "adversarial", DiscriminatorConfig, variant)
    torch.manual_seed(context.seed)  # the discriminator's initialization
    reward = AdversarialReward(expert_inputs, features, config, context.seed)
    return train_on_learned_reward(context, reward, name, variant, reward_phase="discriminator")


class GAIfO(Configured):
    """Generative Adversarial Imitation from Observation (Torabi, Warnell & Stone 2019),
    Algorithm 1: D(s, s') on state transitions only, TRPO on -log D(s, s')."""

    name = "gaifo"
    version = "2.0"  # 2.0: the tuned core (agents/configs/README.md); 1.0 rows are archived
    sections = ("rl", "adversarial")
    variant: str | None = None  # the paper's setting

    def train(self, context: TrainContext) -> Policy:
        expert = np.concatenate([transition_features(d.observations[:-1], d.observations[1:]) for d in context.demos])
        return train_adversarial(context, expert, transitions, self.name, self.variant)


class GAIL(Configured):
    """Generative Adversarial Imitation Learning (Ho & Ermon 2016): D(s, a). It reads the
    demonstrator's actions (the paper's upper reference, not an IfO method)."""

    name = "gail"
    version = "2.0"
    sections = ("rl", "adversarial")
    uses_expert_actions = True
    variant: str | None = None

    def train(self, context: TrainContext) -> Policy:
        if context.obs_type == "pixels":
            raise ValueError("GAIL is not run on pixel tasks, as in the paper (its D would have to mix actions "
                             "with images); evaluate it on the low-dim tasks, or GAIfO on pixels")
        demos = context.demos_with_actions()  # each with its actions
        expert = np.concatenate([np.hstack([d.observations[:-1], np.clip(cast(np.ndarray, d.actions), -1, 1)])
                                 for d in demos])
        return train_adversarial(context, expert, state_actions, self.name, self.variant)


class GAIfOPPO(GAIfO):
    """GAIfO with the options of ``[variants.ppo]``: PPO instead of TRPO, running observation
    normalization for the policy, and the discriminator's inputs standardized."""

    name = "gaifo-ppo"
    variant = "ppo"


class GAIfONorm(GAIfO):
    """GAIfO with the options of ``[variants.norm]``: the paper's TRPO, with the policy's
    observations and the discriminator's inputs normalized as in :class:`GAIfOPPO`; it
    separates the effect of the normalization from that of PPO."""

    name = "gaifo-norm"
    variant = "norm"


class GAILPPO(GAIL):
    """GAIL with the options of ``[variants.ppo]`` (as :class:`GAIfOPPO`)."""

    name = "gail-ppo"
    variant = "ppo"
