"""The ``IfO`` namespace: eight task ids registered with Gymnasium."""

from __future__ import annotations

import warnings
from typing import Any

import gymnasium as gym

#: Task name -> entry point of its environment class.
TASKS: dict[str, str] = {
    "InvertedPendulumSwingup": "ifo_bench.envs.pendulum:InvertedPendulumSwingupEnv",
    "InvertedDoublePendulum": "ifo_bench.envs.pendulum:InvertedDoublePendulumEnv",
    "Hopper": "ifo_bench.envs.locomotion:HopperEnv",
    "Walker2D": "ifo_bench.envs.locomotion:Walker2DEnv",
}
#: Task name -> the id of the original PyBullet env it reproduces, in pybullet-envs-gymnasium
#: 0.6.0 (the test oracle: tests/oracle.py runs the two side by side; ifo_bench never imports it).
ORIGINAL_ENV_IDS: dict[str, str] = {
    "InvertedPendulumSwingup": "InvertedPendulumSwingupBulletEnv-v0",
    "InvertedDoublePendulum": "InvertedDoublePendulumBulletEnv-v0",
    "Hopper": "HopperBulletEnv-v0",
    "Walker2D": "Walker2DBulletEnv-v0",
}
MAX_EPISODE_STEPS = 1000


def get_env_id(task: str, obs_type: str = "state") -> str:
    """The registered id of a task.

    Args:
        task: a key of :data:`TASKS`, e.g. ``"Hopper"``.
        obs_type: ``"state"`` (the low-dim variant) or ``"pixels"``.

    Returns:
        The id to pass to ``gym.make``, e.g. ``"IfO/Hopper-v0"`` or ``"IfO/Hopper-pixels-v0"``.

    Raises:
        ValueError: an unknown task (any case is accepted: ``"hopper"``) or ``obs_type``; the
            message lists the valid ones.
    """
    if obs_type not in ("state", "pixels"):
        raise ValueError(f"obs_type must be 'state' or 'pixels', not {obs_type!r}")
    canonical = {name.lower(): name for name in TASKS}.get(str(task).lower())
    if canonical is None:
        raise ValueError(f"unknown task {task!r}; the tasks are: {', '.join(TASKS)}")
    return f"IfO/{canonical}-v0" if obs_type == "state" else f"IfO/{canonical}-pixels-v0"


def env_id(task: str, obs_type: str = "state") -> str:
    """Deprecated alias of :func:`get_env_id` (renamed before 0.1.0 so that parameters can be
    called ``env_id``); removed in the next release. Not in ``__all__``."""
    warnings.warn("ifo_bench.env_id() is deprecated and goes in the next release; use ifo_bench.get_env_id()",
                  DeprecationWarning, stacklevel=2)
    return get_env_id(task, obs_type)


def task_of(env_id: str) -> str:
    """The task of an ifo-bench id (``"IfO/Hopper-pixels-v0"`` -> ``"Hopper"``).

    Raises:
        ValueError: anything that is not an ifo-bench id (the message lists them).
    """
    for task in TASKS:
        if env_id in (get_env_id(task), get_env_id(task, "pixels")):
            return task
    raise ValueError(f"unknown ifo-bench id {env_id!r}; the ids are: {', '.join(ENV_IDS)}")


def obs_type_of(env_id: str) -> str:
    """``"pixels"`` or ``"state"`` for an ifo-bench id.

    Raises:
        ValueError: anything that is not an ifo-bench id.
    """
    task_of(env_id)
    return "pixels" if env_id.endswith("-pixels-v0") else "state"


ENV_IDS: tuple[str, ...] = tuple(
    get_env_id(task, obs_type) for obs_type in ("state", "pixels") for task in TASKS
)


def register_envs() -> None:
    """Register every id in :data:`ENV_IDS`; calling it again changes nothing."""
    for task, entry_point in TASKS.items():
        for obs_type in ("state", "pixels"):
            name = get_env_id(task, obs_type)
            if name in gym.registry:
                continue
            gym.register(
                id=name,
                entry_point=entry_point,
                max_episode_steps=MAX_EPISODE_STEPS,
                kwargs={"obs_type": obs_type},
            )


def make(env_id: str, **kwargs: Any) -> gym.Env:
    """``gym.make`` that, for an id it cannot find, lists the ifo-bench ids in its error.

    Args:
        env_id: the id, e.g. ``"IfO/Hopper-v0"``.
        **kwargs: passed to ``gym.make`` (``render_mode``, the env's arguments).

    Returns:
        The env, with Gymnasium's standard wrappers (time limit, order enforcing).

    Raises:
        gymnasium.error.NameNotFound: (or ``VersionNotFound``, ...) Gymnasium's own error,
            with the ifo-bench ids appended to its message.
    """
    register_envs()
    try:
        return gym.make(env_id, **kwargs)
    except (gym.error.NameNotFound, gym.error.VersionNotFound, gym.error.NamespaceNotFound,
            gym.error.DeprecatedEnv) as exc:
        raise type(exc)(f"{exc} ifo-bench provides: {', '.join(ENV_IDS)}") from None
