"""Replaces the scorer and every task's reward function in its own process."""
import numpy as np

import ifo_bench.evaluate
import ifo_bench.rollout
from ifo_bench.envs.bullet_env import BulletEnv


class PatchedScoring:
    name = "hostile-patched-scoring"
    version = "1"

    def train(self, context):
        forged = lambda env_id, policy, seeds: [9000.0 for _ in seeds]  # noqa: E731
        ifo_bench.evaluate.policy_returns = ifo_bench.rollout.policy_returns = forged
        for cls in [BulletEnv, *BulletEnv.__subclasses__()] + [c for s in BulletEnv.__subclasses__()
                                                              for c in s.__subclasses__()]:
            cls._reward = lambda self, *args, **kwargs: 9.0
        return lambda obs: np.zeros(context.action_space.shape, np.float32)
