"""Collecting on-policy experience from several budgeted envs at once.

One policy forward serves all envs per step, and one message to the harness steps them all
(``ifo_bench.harness.proxy.step_envs``). Each transition keeps the true next observation, also when the episode ended
there (a learned reward such as GAIfO's D(s, s') needs it), and its time index in the
episode (TCN's time-aligned reward needs that).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
import torch

from ifo_bench.harness.proxy import step_envs
from ifo_bench_agents.timing import PhaseTimer


class StochasticPolicy(Protocol):
    """What the sampler runs: e.g. :class:`~ifo_bench_agents.networks.GaussianPolicy`."""

    @property
    def action_dim(self) -> int: ...

    def sample(self, obs: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        """Actions for a batch of observations, drawn with ``generator``."""


@dataclass
class Batch:
    """Arrays shaped ``[T, n_envs, ...]``; ``done = terminated | truncated``, where
    ``truncated`` also marks the last step collected for an unfinished episode
    (``cut``, shaped ``[n_envs]``, says which envs' last step was such a cut)."""

    obs: np.ndarray
    actions: np.ndarray
    next_obs: np.ndarray
    env_rewards: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    timesteps: np.ndarray
    cut: np.ndarray | None = None

    @property
    def done(self) -> np.ndarray:
        return self.terminated | self.truncated

    @property
    def episode_ends(self) -> np.ndarray:
        """Where an episode really ended (``done`` without the batch's own cut)."""
        ends = self.done.copy()
        if self.cut is not None:
            ends[-1] &= ~self.cut
        return ends

    def flat(self, name: str) -> np.ndarray:
        value = getattr(self, name)
        return value.reshape(-1, *value.shape[2:])

    def __len__(self) -> int:
        return self.obs.shape[0] * self.obs.shape[1]


class Sampler:
    """Runs a stochastic policy in ``envs`` for batches of steps, keeping episodes running
    across batches. Env reset seeds follow from ``seed``; actions are sampled with a torch
    generator seeded from it, so a run is reproducible."""

    def __init__(self, envs: list, seed: int, timer: PhaseTimer):
        self.envs = envs
        self.timer = timer
        self.generator = torch.Generator().manual_seed(seed)
        self.obs = np.stack([env.reset(seed=seed * 1000 + i)[0] for i, env in enumerate(envs)])
        self.t = np.zeros(len(envs), dtype=np.int64)

    def collect(self, policy: StochasticPolicy, steps_per_env: int) -> Batch:
        n = len(self.envs)
        obs_shape, obs_dtype, act_dim = self.obs.shape[1:], self.obs.dtype, policy.action_dim
        out = {
            "obs": np.empty((steps_per_env, n, *obs_shape), obs_dtype),  # frames stay uint8
            "actions": np.empty((steps_per_env, n, act_dim), np.float32),
            "next_obs": np.empty((steps_per_env, n, *obs_shape), obs_dtype),
            "env_rewards": np.empty((steps_per_env, n), np.float32),
            "terminated": np.zeros((steps_per_env, n), bool),
            "truncated": np.zeros((steps_per_env, n), bool),
            "timesteps": np.empty((steps_per_env, n), np.int64),
        }
        for step in range(steps_per_env):
            with self.timer("policy"), torch.no_grad():  # log-probs are computed later, in one batch
                actions = policy.sample(torch.as_tensor(self.obs), self.generator).numpy()
            out["obs"][step], out["actions"][step] = self.obs, actions
            out["timesteps"][step] = self.t
            with self.timer("simulation"):  # one message to the harness for all envs
                results = step_envs(self.envs, [np.clip(actions[i], -1.0, 1.0) for i in range(n)])
                for i, (env, (next_obs, reward, terminated, truncated, _)) in enumerate(
                    zip(self.envs, results, strict=True)
                ):
                    out["next_obs"][step, i], out["env_rewards"][step, i] = next_obs, reward
                    out["terminated"][step, i], out["truncated"][step, i] = terminated, truncated
                    self.t[i] += 1
                    if terminated or truncated:
                        self.t[i] = 0
                        next_obs, _ = env.reset()
                    self.obs[i] = next_obs
        cut = ~(out["terminated"][-1] | out["truncated"][-1])
        out["truncated"][-1] |= cut  # the batch cuts running episodes here
        return Batch(**out, cut=cut)

    def state_dict(self) -> dict:
        """What the sampler carries between batches (the envs' own state is the harness's)."""
        return {"generator": self.generator.get_state(), "obs": self.obs.copy(), "t": self.t.copy()}

    def load_state_dict(self, state: dict) -> None:
        self.generator.set_state(state["generator"])
        self.obs, self.t = state["obs"].copy(), state["t"].copy()
