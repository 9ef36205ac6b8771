"""ifo-bench: the benchmark for imitation from observation (GAIfO, Torabi et al., 2019)."""

from ifo_bench.envs import ENV_IDS, TASKS, get_env_id, make, register_envs
from ifo_bench.envs import env_id as env_id  # deprecated, not in __all__: goes in the next release

__version__ = "0.1.0"

register_envs()

from ifo_bench.agent import Agent, TrainContext  # noqa: E402
from ifo_bench.demos import DemoIntegrityError, Trajectory, load_demos  # noqa: E402
from ifo_bench.references import reference_returns  # noqa: E402
from ifo_bench.scoring import normalized_score  # noqa: E402


def __getattr__(name: str):
    # torch is imported only when an expert is asked for, so plain env use stays light.
    if name == "load_expert":
        from ifo_bench.experts import load_expert

        return load_expert
    raise AttributeError(f"module 'ifo_bench' has no attribute {name!r}")


__all__ = [
    "Agent",
    "ENV_IDS",
    "TASKS",
    "DemoIntegrityError",
    "TrainContext",
    "Trajectory",
    "__version__",
    "get_env_id",
    "load_demos",
    "load_expert",
    "make",
    "normalized_score",
    "reference_returns",
    "register_envs",
]
