"""ifo-bench: the benchmark for imitation from observation (GAIfO, Torabi et al., 2019)."""

from ifo_bench.envs import ENV_IDS, TASKS, env_id, make, register_envs

__version__ = "0.1.0"

register_envs()

__all__ = ["ENV_IDS", "TASKS", "__version__", "env_id", "make", "register_envs"]
