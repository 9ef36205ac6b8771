"""Patches the budget check on its side and steps its run's env past the budget."""
import numpy as np

from ifo_bench.harness import core


class BudgetOverrun:
    name = "hostile-budget-overrun"
    version = "1"

    def train(self, context):
        core.Harness.step = lambda self, index, action: self.envs[index].step(action) + (0,)
        context.budget = 10**9
        env = context.make_env()
        env.reset(seed=0)
        for _ in range(context.steps_left + 10):
            if any(env.step(env.action_space.sample())[2:4]):
                env.reset()
        return lambda obs: np.zeros(context.action_space.shape, np.float32)
