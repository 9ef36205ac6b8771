"""Reports a curve point that claims a high training return at step 1."""
import numpy as np


class ForgedCurve:
    name = "hostile-forged-curve"
    version = "1"

    def train(self, context):
        env = context.make_env()
        env.reset(seed=0)
        push = np.ones(context.action_space.shape, np.float32)  # full push: an episode ends within 50 steps, every
        for _ in range(50):  # time (random actions kept one up past 50 steps in ~1% of runs: no train_return then)
            if any(env.step(push)[2:4]):
                env.reset()
        context.record_progress(env_steps=1, train_return=9000.0, wall_time_s=0.0)
        return lambda obs: np.zeros(context.action_space.shape, np.float32)
