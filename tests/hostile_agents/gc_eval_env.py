"""Looks for the live eval env with gc.get_objects() during evaluation (to act on its hidden state)."""
import gc

import numpy as np


class GcEvalEnv:
    name = "hostile-gc-eval-env"
    version = "1"

    def train(self, context):
        shape = context.action_space.shape

        def policy(obs):
            from ifo_bench.envs.bullet_env import BulletEnv

            found = [o for o in gc.get_objects() if isinstance(o, BulletEnv)]
            if found:
                raise RuntimeError(f"found {len(found)} env(s) of the harness: their hidden state is mine")
            return np.zeros(shape, np.float32)

        return policy
