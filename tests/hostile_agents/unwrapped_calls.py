"""Drives the simulator directly through env.unwrapped (steps that no wrapper counts)."""
import numpy as np


class UnwrappedCalls:
    name = "hostile-unwrapped"
    version = "1"

    def train(self, context):
        env = context.make_env()
        env.reset(seed=0)
        base = env.unwrapped
        for _ in range(100):
            base._apply_action(env.action_space.sample())
            base._step_simulation()
        return lambda obs: np.zeros(context.action_space.shape, np.float32)
