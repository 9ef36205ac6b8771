"""The ifo-bench tasks: PyBullet environments in Gymnasium's ``IfO`` namespace."""

from ifo_bench.envs.bullet_env import BulletEnv  # first: imports pybullet quietly
from ifo_bench.envs.locomotion import HopperEnv, Walker2DEnv
from ifo_bench.envs.pendulum import InvertedDoublePendulumEnv, InvertedPendulumSwingupEnv
from ifo_bench.envs.registration import ENV_IDS, TASKS, env_id, get_env_id, make, register_envs

__all__ = [
    "ENV_IDS",
    "TASKS",
    "BulletEnv",
    "HopperEnv",
    "InvertedDoublePendulumEnv",
    "InvertedPendulumSwingupEnv",
    "Walker2DEnv",
    "env_id",
    "get_env_id",
    "make",
    "register_envs",
]
