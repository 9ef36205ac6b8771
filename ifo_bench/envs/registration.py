"""The ``IfO`` namespace: eight task ids registered with Gymnasium."""

from __future__ import annotations

import gymnasium as gym

#: Task name -> entry point of its environment class.
TASKS: dict[str, str] = {
    "InvertedPendulumSwingup": "ifo_bench.envs.pendulum:InvertedPendulumSwingupEnv",
    "InvertedDoublePendulum": "ifo_bench.envs.pendulum:InvertedDoublePendulumEnv",
    "Hopper": "ifo_bench.envs.locomotion:HopperEnv",
    "Walker2D": "ifo_bench.envs.locomotion:Walker2DEnv",
}
MAX_EPISODE_STEPS = 1000


def env_id(task: str, obs_type: str = "state") -> str:
    """The registered id of ``task`` with a ``"state"`` or ``"pixels"`` observation."""
    return f"IfO/{task}-v0" if obs_type == "state" else f"IfO/{task}-pixels-v0"


def task_of(env_id_: str) -> str:
    """The task of an ifo-bench id (``"IfO/Hopper-pixels-v0"`` -> ``"Hopper"``).

    Raises ``ValueError`` listing the ids for anything that is not one of them.
    """
    for task in TASKS:
        if env_id_ in (env_id(task), env_id(task, "pixels")):
            return task
    raise ValueError(f"unknown ifo-bench id {env_id_!r}; the ids are: {', '.join(ENV_IDS)}")


def obs_type_of(env_id_: str) -> str:
    """``"pixels"`` or ``"state"`` for an ifo-bench id."""
    task_of(env_id_)
    return "pixels" if env_id_.endswith("-pixels-v0") else "state"


ENV_IDS: tuple[str, ...] = tuple(
    env_id(task, obs_type) for obs_type in ("state", "pixels") for task in TASKS
)


def register_envs() -> None:
    """Register every id in :data:`ENV_IDS`; calling it again changes nothing."""
    for task, entry_point in TASKS.items():
        for obs_type in ("state", "pixels"):
            name = env_id(task, obs_type)
            if name in gym.registry:
                continue
            gym.register(
                id=name,
                entry_point=entry_point,
                max_episode_steps=MAX_EPISODE_STEPS,
                kwargs={"obs_type": obs_type},
            )


def make(env_id_: str, **kwargs) -> gym.Env:
    """``gym.make`` that, for an id it cannot find, lists the ifo-bench ids in its error.

    The error raised is Gymnasium's own (``NameNotFound``, ``VersionNotFound``, ...), with
    our ids appended to its message.
    """
    register_envs()
    try:
        return gym.make(env_id_, **kwargs)
    except (gym.error.NameNotFound, gym.error.VersionNotFound, gym.error.NamespaceNotFound,
            gym.error.DeprecatedEnv) as exc:
        raise type(exc)(f"{exc} ifo-bench provides: {', '.join(ENV_IDS)}") from None
