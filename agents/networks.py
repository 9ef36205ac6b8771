"""The networks every reference agent builds from: MLPs, a Gaussian policy, a running normalizer."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np
import torch
from torch import nn

from ifo_bench_agents.vision import TRUNK_FEATURES, PolicyCNN, as_network_input, as_shape, is_pixels

ACTIVATIONS = {"tanh": nn.Tanh, "relu": nn.ReLU}


def mlp(in_dim: int, out_dim: int, hidden: Sequence[int], activation: str = "tanh") -> nn.Sequential:
    """``in_dim -> hidden... -> out_dim``, with ``activation`` between layers and a linear output."""
    layers: list[nn.Module] = []
    for width in hidden:
        layers += [nn.Linear(in_dim, width), ACTIVATIONS[activation]()]
        in_dim = width
    layers.append(nn.Linear(in_dim, out_dim))
    return nn.Sequential(*layers)


def network_for(obs_shape: int | Sequence[int], out_dim: int, hidden: Sequence[int], activation: str) -> nn.Sequential:
    """The network from an observation to ``out_dim`` outputs: an MLP for a vector, the
    paper's policy CNN (:class:`~ifo_bench_agents.vision.PolicyCNN`) and a linear output for
    a frame stack. Its last module is the linear output layer either way."""
    shape = as_shape(obs_shape)
    if is_pixels(shape):
        return nn.Sequential(PolicyCNN(shape), nn.Linear(TRUNK_FEATURES, out_dim))
    return mlp(int(shape[0]), out_dim, hidden, activation)


def _vector_dim(obs_shape: Sequence[int]) -> int:
    """The width a running normalizer needs (1 for frames, which are never normalized so)."""
    return 1 if is_pixels(obs_shape) else int(obs_shape[0])


class Standardize(nn.Module):
    """Fixed per-feature standardization ``(x - mean) / std``, with the statistics of one data
    set (:meth:`fit`); the identity until fitted."""

    mean: torch.Tensor
    std: torch.Tensor

    def __init__(self, dim: int):
        super().__init__()
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("std", torch.ones(dim))

    def fit(self, x: np.ndarray) -> Standardize:
        self.mean.copy_(torch.as_tensor(x.mean(0), dtype=torch.float32))
        self.std.copy_(torch.as_tensor(x.std(0) + 1e-6, dtype=torch.float32))
        return self

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / self.std


class RunningNorm(nn.Module):
    """Per-feature running mean/std (Chan et al.'s parallel update); identity until updated.

    Kept as buffers so that a returned policy carries the statistics it was trained with.
    """

    mean: torch.Tensor
    var: torch.Tensor
    count: torch.Tensor

    def __init__(self, dim: int, clip: float = 10.0, enabled: bool = True):
        super().__init__()
        self.enabled = enabled
        self.clip = clip
        self.register_buffer("mean", torch.zeros(dim, dtype=torch.float64))
        self.register_buffer("var", torch.ones(dim, dtype=torch.float64))
        self.register_buffer("count", torch.tensor(1e-4, dtype=torch.float64))

    @torch.no_grad()
    def update(self, x: np.ndarray) -> None:
        if not self.enabled:
            return
        batch = torch.as_tensor(x, dtype=torch.float64).reshape(-1, self.mean.shape[0])
        batch_mean, batch_var, n = batch.mean(0), batch.var(0, unbiased=False), batch.shape[0]
        delta, total = batch_mean - self.mean, self.count + n
        self.mean += delta * n / total
        self.var = (self.var * self.count + batch_var * n + delta**2 * self.count * n / total) / total
        self.count = total

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.enabled:
            return x
        std = torch.sqrt(self.var + 1e-8).to(x.dtype)
        return torch.clamp((x - self.mean.to(x.dtype)) / std, -self.clip, self.clip)


class GaussianPolicy(nn.Module):
    """A diagonal Gaussian over actions: mean from an MLP of the (normalized) observation,
    or from the paper's CNN of a frame stack, and a state-independent log standard
    deviation, as in TRPO's and GAIL's experiments. ``obs_shape``: an int or a shape."""

    def __init__(self, obs_shape: Sequence[int] | int, act_dim: int, hidden: Sequence[int], activation: str,
                 log_std_init: float, normalize_obs: bool):
        super().__init__()
        shape = as_shape(obs_shape)
        if normalize_obs and is_pixels(shape):
            raise ValueError("normalize_obs is for low-dim observations; frames are scaled to [0, 1] instead")
        self.obs_norm = RunningNorm(_vector_dim(shape), enabled=normalize_obs)
        self.mean_net = network_for(shape, act_dim, hidden, activation)
        self.log_std = nn.Parameter(torch.full((act_dim,), float(log_std_init)))
        head = self.mean_net[-1]
        assert isinstance(head, nn.Linear)
        with torch.no_grad():  # small initial actions: the policy starts near "do nothing"
            head.weight.mul_(0.01)
            head.bias.zero_()

    @property
    def action_dim(self) -> int:
        return self.log_std.shape[0]

    def mean_action(self, obs: torch.Tensor) -> torch.Tensor:
        return self.mean_net(self.obs_norm(obs))

    def sample(self, obs: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        """Actions drawn from the policy at ``obs`` (what the sampler explores with)."""
        mean = self.mean_action(obs)
        return mean + self.log_std.exp() * torch.randn(mean.shape, generator=generator)

    def distribution(self, obs: torch.Tensor) -> torch.distributions.Normal:
        return torch.distributions.Normal(self.mean_action(obs), self.log_std.exp(), validate_args=False)

    def log_prob(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        return self.distribution(obs).log_prob(actions).sum(-1)


class ValueFunction(nn.Module):
    def __init__(self, obs_shape: Sequence[int] | int, hidden: Sequence[int], activation: str, obs_norm: RunningNorm):
        super().__init__()
        self.obs_norm = obs_norm  # shared with the policy: one set of statistics
        self.net = network_for(obs_shape, 1, hidden, activation)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(self.obs_norm(obs)).squeeze(-1)


class DeterministicPolicy:
    """What an agent returns: ``obs -> action`` with a frozen network, numpy in and out.

    ``forward`` maps a float32 batch of observations to actions; the result is clipped to
    ``[-1, 1]`` (every ifo-bench action space).
    """

    def __init__(self, forward: nn.Module):
        self.forward = forward.eval()

    @torch.no_grad()
    def __call__(self, obs: np.ndarray) -> np.ndarray:
        action = self.forward(as_network_input(np.asarray(obs)).unsqueeze(0))[0]
        return np.clip(action.numpy(), -1.0, 1.0).astype(np.float32)


class MeanActing(Protocol):
    """A policy module with a mean action: :class:`GaussianPolicy`, DACfO's squashed actor."""

    def mean_action(self, obs: torch.Tensor) -> torch.Tensor: ...


class PolicyMean(nn.Module):
    """The mean action of a policy module (its deterministic version)."""

    def __init__(self, policy: MeanActing):
        super().__init__()
        self.policy = policy

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.policy.mean_action(obs)
