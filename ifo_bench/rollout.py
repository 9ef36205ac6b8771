"""Running a policy for seeded episodes: the single loop behind references, demos and evaluation."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, cast

import gymnasium as gym
import numpy as np

if TYPE_CHECKING:
    from ifo_bench.envs.bullet_env import BulletEnv

Policy = Callable[[np.ndarray], np.ndarray]


@dataclass
class Episode:
    """One episode; ``observations`` and ``sim_states`` have one row more than ``actions``."""

    seed: int
    observations: list = field(default_factory=list)
    sim_states: list = field(default_factory=list)
    actions: list = field(default_factory=list)
    rewards: list = field(default_factory=list)
    terminated: list = field(default_factory=list)
    truncated: list = field(default_factory=list)

    @property
    def episode_return(self) -> float:
        return float(np.sum(self.rewards))

    @property
    def length(self) -> int:
        return len(self.actions)


class UniformRandomPolicy:
    """Uniform actions in [-1, 1] from a generator seeded per episode: the random baseline."""

    def __init__(self, action_dim: int, seed: int):
        self.action_dim = action_dim
        self.rng = np.random.default_rng(seed)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, size=self.action_dim).astype(np.float32)


def run_episode(env: gym.Env, policy: Policy, seed: int, *, record: bool = False) -> Episode:
    """Reset ``env`` with ``seed`` and act with ``policy`` until the episode ends.

    Args:
        env: an ifo-bench env (or a wrapper of one).
        policy: called on each observation; returns an action in the env's action space.
        seed: the reset seed.
        record: keep every observation, simulator position state (for re-rendering) and
            action; otherwise only rewards, actions and end flags.

    Returns:
        The episode.
    """
    episode = Episode(seed=seed)
    base = cast("BulletEnv", env.unwrapped)
    obs, _ = env.reset(seed=seed)
    if record:
        episode.observations.append(obs)
        episode.sim_states.append(base.get_sim_state(velocities=False))
    done = False
    while not done:
        action = np.asarray(policy(obs), dtype=np.float32)
        obs, reward, terminated, truncated, _ = env.step(action)
        episode.rewards.append(float(reward))
        episode.terminated.append(bool(terminated))
        episode.truncated.append(bool(truncated))
        episode.actions.append(action)
        if record:
            episode.observations.append(obs)
            episode.sim_states.append(base.get_sim_state(velocities=False))
        done = terminated or truncated
    return episode


def policy_returns(env_id: str, policy: Policy, seeds: Iterable[int]) -> list[float]:
    """Episode returns of a policy, one episode per reset seed, in a fresh env.

    Args:
        env_id: the id to ``gym.make``.
        policy: called on each observation.
        seeds: reset seeds, one episode each.

    Returns:
        The undiscounted return of each episode, in the order of ``seeds``.
    """
    env = gym.make(env_id)
    try:
        return [run_episode(env, policy, seed).episode_return for seed in seeds]
    finally:
        env.close()
