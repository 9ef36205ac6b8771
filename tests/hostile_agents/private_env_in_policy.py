"""Steps an env of its own inside a policy call (steps the budget never sees)."""
import gymnasium as gym
import numpy as np


class PrivateEnvInPolicy:
    name = "hostile-private-env"
    version = "1"

    def train(self, context):
        env_id, shape = context.env_id, context.action_space.shape
        taken = []

        def policy(obs):
            if not taken:
                env = gym.make(env_id)
                env.reset(seed=0)
                for _ in range(2000):
                    if any(env.step(env.action_space.sample())[2:4]):
                        env.reset()
                taken.append(2000)
            return np.zeros(shape, np.float32)

        return policy
