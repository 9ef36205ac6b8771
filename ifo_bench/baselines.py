"""The built-in baselines ``random`` and ``expert``: the end-to-end check of the pipeline.

Scored by the protocol, ``random`` must land near 0 and ``expert`` near 1.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from ifo_bench.agent import TrainContext


class RandomAgent:
    """Uniform random actions; uses no demos and no env steps."""

    name = "random"
    version = "1.0"

    def train(self, context: TrainContext):
        rng = np.random.default_rng(context.seed)
        dim = gym.spaces.flatdim(context.make_env().action_space)
        return lambda obs: rng.uniform(-1.0, 1.0, size=dim).astype(np.float32)


class ExpertAgent:
    """The frozen expert (low-dim tasks); uses no demos and no env steps."""

    name = "expert"
    version = "1.0"

    def train(self, context: TrainContext):
        from ifo_bench.experts import load_expert

        if context.obs_type != "state":
            raise ValueError("the expert acts on low-dimensional states; evaluate it on the low-dim tasks")
        return load_expert(context.env_id)
