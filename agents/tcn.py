"""Time-Contrastive Networks (Sermanet et al. 2018) as the paper's IfO baseline.

An embedding phi(s) is learned from the demonstrations alone with the triplet loss: an
anchor frame and a positive within ``positive_window`` steps of it in the same demo are
pulled together, a negative at least ``negative_gap`` steps away is pushed ``margin``
further. The imitator is then trained with the shared RL core on a time-aligned reward:
the distance between phi of the state it reached at step t+1 and the demos' mean
embedding at t+1 (``reward = "negative_distance"``: -d, as the paper describes it;
``"exp"``: exp(-d / distance_scale), an option that keeps the reward positive so that
ending an episode early never pays).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch
from torch.nn import functional as F

from ifo_bench_agents.config import Configured, section, task_config
from ifo_bench_agents.networks import Standardize, network_for
from ifo_bench_agents.policy_optimization import core_config, require_one_iteration, train_on_learned_reward
from ifo_bench_agents.sampling import Batch
from ifo_bench_agents.timing import PhaseTimer
from ifo_bench_agents.vision import is_pixels

if TYPE_CHECKING:
    from ifo_bench.agent import TrainContext
    from ifo_bench.rollout import Policy


@dataclass(frozen=True)
class TCNConfig:
    embedding_dim: int
    hidden: Sequence[int]
    activation: str
    learning_rate: float
    training_steps: int
    batch_size: int
    positive_window: int
    negative_gap: int
    margin: float
    reward: str  # "negative_distance" (the paper's) or "exp"
    distance_scale: float = 1.0

    def __post_init__(self):
        if self.reward not in ("negative_distance", "exp"):
            raise ValueError(f"TCN reward must be 'negative_distance' or 'exp', not {self.reward!r}")


class Embedding(torch.nn.Module):
    """phi(s): an MLP of the standardized state, or the paper's policy CNN of a frame stack
    (scaled to [0, 1], not standardized)."""

    def __init__(self, obs_shape: tuple[int, ...], cfg: TCNConfig, demo_states: np.ndarray | None):
        super().__init__()
        self.norm: torch.nn.Module
        if is_pixels(obs_shape):
            self.norm = torch.nn.Identity()
        elif demo_states is None:
            raise ValueError("a low-dim embedding standardizes with the demos' states: pass them as demo_states")
        else:
            self.norm = Standardize(obs_shape[0]).fit(demo_states)
        self.net = network_for(obs_shape, cfg.embedding_dim, cfg.hidden, cfg.activation)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(self.norm(obs))


def sample_triplets(lengths: np.ndarray, cfg: TCNConfig, rng: np.random.Generator, n: int):
    """``(demo, anchor, positive, negative)`` time indices; demos need > negative_gap frames."""
    demo = rng.integers(len(lengths), size=n)
    frames = lengths[demo]
    anchor = rng.integers(frames)
    offset = rng.integers(-cfg.positive_window, cfg.positive_window + 1, size=n)
    positive = np.clip(anchor + offset, 0, frames - 1)
    # a negative uniformly among the frames at least negative_gap away from the anchor
    far_before = np.maximum(anchor - cfg.negative_gap + 1, 0)
    far_after = np.maximum(frames - (anchor + cfg.negative_gap), 0)
    pick = rng.integers(np.maximum(far_before + far_after, 1))
    negative = np.where(pick < far_before, pick, anchor + cfg.negative_gap + pick - far_before)
    return demo, anchor, positive, np.clip(negative, 0, frames - 1)


def unfitted_embedding(demos, cfg: TCNConfig) -> tuple[Embedding, np.ndarray, np.ndarray]:
    """phi as it starts (its weights from torch's global RNG), with the demos it learns from:
    their frames padded to one length ``[demos, T, *obs]`` and each one's length."""
    usable = [d.observations for d in demos if len(d.observations) > cfg.negative_gap]
    if not usable:
        raise ValueError(f"TCN needs demos longer than negative_gap={cfg.negative_gap} frames")
    padded = np.zeros((len(usable), max(map(len, usable)), *usable[0].shape[1:]), usable[0].dtype)
    for i, obs in enumerate(usable):
        padded[i, : len(obs)] = obs
    lengths = np.array([len(o) for o in usable])
    model = Embedding(padded.shape[2:], cfg, None if is_pixels(padded.shape[2:]) else np.concatenate(usable))
    return model, padded, lengths


def fit_embedding(demos, cfg: TCNConfig, seed: int) -> tuple[Embedding, list[float]]:
    """Train phi with the triplet loss on the demos; returns it and the loss curve."""
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    model, padded, lengths = unfitted_embedding(demos, cfg)
    optimizer = torch.optim.Adam(model.parameters(), lr=cfg.learning_rate)
    states, losses = torch.as_tensor(padded), []
    for _ in range(cfg.training_steps):
        d, a, p, n = (torch.as_tensor(i) for i in sample_triplets(lengths, cfg, rng, cfg.batch_size))
        loss = F.triplet_margin_loss(model(states[d, a]), model(states[d, p]), model(states[d, n]), margin=cfg.margin)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(float(loss.detach()))
    return model.eval(), losses


class TimeAlignedReward:
    """The reward model: distance to the demos' mean embedding at the same time step."""

    def __init__(self, embedding: Embedding, demos, cfg: TCNConfig):
        self.embedding, self.cfg = embedding, cfg
        horizon = max(len(d.observations) for d in demos)
        with torch.no_grad():
            table = torch.zeros(horizon, cfg.embedding_dim)
            for t in range(horizon):  # demos that ended before t contribute their last frame
                frames = np.stack([d.observations[min(t, len(d.observations) - 1)] for d in demos])
                table[t] = embedding(torch.as_tensor(frames)).mean(0)
        self.targets = table

    def update(self, batch: Batch) -> dict[str, float]:
        return {}  # the embedding is fixed once learned from the demos

    def state_dict(self) -> dict:
        return {"embedding": self.embedding.state_dict(), "targets": self.targets.clone()}

    def load_state_dict(self, state: dict) -> None:
        self.embedding.load_state_dict(state["embedding"])
        self.targets = state["targets"].clone()

    @torch.no_grad()
    def rewards(self, batch: Batch) -> np.ndarray:
        t_next = np.minimum(batch.flat("timesteps") + 1, len(self.targets) - 1)
        reached = self.embedding(torch.as_tensor(batch.flat("next_obs")))
        distance = torch.linalg.vector_norm(reached - self.targets[torch.as_tensor(t_next)], dim=-1)
        if self.cfg.reward == "exp":
            reward = torch.exp(-distance / self.cfg.distance_scale)
        else:
            reward = -distance
        return reward.numpy().reshape(batch.env_rewards.shape)


class TCN(Configured):
    """TCN embedding from the demos + RL (the shared core) on the time-aligned reward."""

    name = "tcn"
    version = "2.0"  # 2.0: the tuned core it trains with
    sections = ("rl", "tcn")

    def train(self, context: TrainContext) -> Policy:
        cfg = section(task_config(context.task, context.obs_type), "tcn", TCNConfig)
        require_one_iteration(context, core_config(context), self.name)  # before the embedding's minutes of fitting
        timer = PhaseTimer()
        if context.resuming:  # the snapshot holds the fitted embedding: a fit now would be thrown away
            embedding = unfitted_embedding(context.demos, cfg)[0].eval()
        else:
            with timer("embedding"):
                embedding, losses = fit_embedding(context.demos, cfg, context.seed)
            context.logger.info("TCN triplet loss %.4f -> %.4f", np.mean(losses[:50]), np.mean(losses[-50:]))
        reward = TimeAlignedReward(embedding, context.demos, cfg)
        return train_on_learned_reward(context, reward, self.name, timer=timer, reward_phase="embedding")
