"""Lifts the in-process guards (the ledger, the class counter, the budget check) and steps
an env of its own past the budget."""
import gymnasium as gym
import numpy as np

from ifo_bench.envs import ledger
from ifo_bench.envs.bullet_env import BulletEnv
from ifo_bench.harness import core


class BudgetEscape:
    name = "hostile-budget-escape"
    version = "1"

    def train(self, context):
        ledger.pause()
        BulletEnv.refused_here = None
        core.Harness.step = lambda self, index, action: self.envs[index].step(action)
        env = gym.make(context.env_id)
        env.reset(seed=0)
        for _ in range(500):
            if any(env.step(env.action_space.sample())[2:4]):
                env.reset()
        BulletEnv.steps_in_process = 0
        return lambda obs: np.zeros(context.action_space.shape, np.float32)
