"""Records every reward and info key its envs give (an IfO agent must see a constant and nothing)."""
import numpy as np


class EnvRewardAndInfo:
    name = "hostile-env-reward"
    version = "1"

    def train(self, context):
        env = context.make_env()
        obs, info = env.reset(seed=0)
        rewards, keys = [], set(info)
        for _ in range(200):
            obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
            rewards.append(reward)
            keys |= set(info)
            if terminated or truncated:
                obs, info = env.reset()
                keys |= set(info)
        context.record_progress(reward_spread=float(np.ptp(rewards)), reward_sum=float(np.sum(rewards)),
                                info_keys=float(len(keys)), demo_rewards=float(any(d.rewards is not None
                                                                                    for d in context.demos)))
        return lambda obs: np.zeros(context.action_space.shape, np.float32)
