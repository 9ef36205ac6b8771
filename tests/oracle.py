"""Running our envs side by side with ``pybullet-envs-gymnasium``, the test oracle."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

import ifo_bench
from ifo_bench.envs.registration import ORIGINAL_ENV_IDS


def make_reference(task: str) -> gym.Env:
    """The original PyBullet env of ``task`` (pybullet-envs-gymnasium 0.6.0)."""
    import pybullet_envs_gymnasium  # noqa: F401  (registers the original ids)

    return gym.make(ORIGINAL_ENV_IDS[task])


def rollout_pair(task: str, seed: int, episodes: int, action_scale: float, max_steps: int = 1000):
    """Yield ``(ours, theirs)`` transition tuples for the same seed and actions."""
    ours = gym.make(ifo_bench.get_env_id(task))
    theirs = make_reference(task)
    actions = np.random.default_rng(seed + 12345)
    try:
        for episode in range(episodes):
            kwargs = {"seed": seed} if episode == 0 else {}
            yield "reset", ours.reset(**kwargs)[0], theirs.reset(**kwargs)[0]
            for _ in range(max_steps):
                a = (action_scale * actions.uniform(-1.2, 1.2, size=ours.action_space.shape)).astype(np.float32)
                mine = ours.step(a.copy())
                ref = theirs.step(a.copy())
                yield "step", mine, ref
                if mine[2] or mine[3] or ref[2] or ref[3]:
                    break
    finally:
        ours.close()
        theirs.close()
