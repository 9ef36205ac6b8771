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
#: Pixel variants whose view changed since v0: task -> (the version of its pixel id now, the
#: entry point of that version). A changed view is another task (its rows are another
#: computation), so it gets a new version; the old id stays registered for its old rows.
PIXEL_VERSIONS: dict[str, tuple[int, str]] = {
    # v1: a camera that follows the cart at 1.3 m, with posts under the rail; v0's fixed camera
    # at 2.7 m draws the second pole's angle and the poles' motion below a pixel (docs/tasks.md)
    "InvertedDoublePendulum": (1, "ifo_bench.envs.pendulum:InvertedDoublePendulumFollowingEnv"),
}
MAX_EPISODE_STEPS = 1000


def get_env_id(task: str, obs_type: str = "state") -> str:
    """The registered id of a task.

    Args:
        task: a key of :data:`TASKS`, e.g. ``"Hopper"``.
        obs_type: ``"state"`` (the low-dim variant) or ``"pixels"``.

    Returns:
        The id to pass to ``gym.make``, e.g. ``"IfO/Hopper-v0"`` or ``"IfO/Hopper-pixels-v0"``:
        the current version of the variant (:data:`PIXEL_VERSIONS`).

    Raises:
        ValueError: an unknown task (any case is accepted: ``"hopper"``) or ``obs_type``; the
            message lists the valid ones.
    """
    if obs_type not in ("state", "pixels"):
        raise ValueError(f"obs_type must be 'state' or 'pixels', not {obs_type!r}")
    canonical = {name.lower(): name for name in TASKS}.get(str(task).lower())
    if canonical is None:
        raise ValueError(f"unknown task {task!r}; the tasks are: {', '.join(TASKS)}")
    if obs_type == "state":
        return f"IfO/{canonical}-v0"
    return f"IfO/{canonical}-pixels-v{PIXEL_VERSIONS.get(canonical, (0, ''))[0]}"


def env_id(task: str, obs_type: str = "state") -> str:
    """Deprecated alias of :func:`get_env_id` (renamed before 0.1.0 so that parameters can be
    called ``env_id``); removed in the next release. Not in ``__all__``."""
    warnings.warn("ifo_bench.env_id() is deprecated and goes in the next release; use ifo_bench.get_env_id()",
                  DeprecationWarning, stacklevel=2)
    return get_env_id(task, obs_type)


#: The registered ids of every version: id -> (task, obs type, entry point). The old versions
#: are there for the rows made on them; only :data:`ENV_IDS` (the current ones) are run.
_REGISTRY: dict[str, tuple[str, str, str]] = {
    **{f"IfO/{task}-v0": (task, "state", entry) for task, entry in TASKS.items()},
    **{f"IfO/{task}-pixels-v0": (task, "pixels", entry) for task, entry in TASKS.items()},
    **{f"IfO/{task}-pixels-v{version}": (task, "pixels", entry)
       for task, (version, entry) in PIXEL_VERSIONS.items()},
}


def task_of(env_id: str) -> str:
    """The task of an ifo-bench id, of any version (``"IfO/Hopper-pixels-v0"`` -> ``"Hopper"``).

    Raises:
        ValueError: anything that is not an ifo-bench id (the message lists them).
    """
    if env_id not in _REGISTRY:
        raise ValueError(f"unknown ifo-bench id {env_id!r}; the ids are: {', '.join(ENV_IDS)}")
    return _REGISTRY[env_id][0]


def obs_type_of(env_id: str) -> str:
    """``"pixels"`` or ``"state"`` for an ifo-bench id.

    Raises:
        ValueError: anything that is not an ifo-bench id.
    """
    task_of(env_id)
    return _REGISTRY[env_id][1]


def version_of(env_id: str) -> int:
    """The version of an ifo-bench id (``"IfO/InvertedDoublePendulum-pixels-v1"`` -> ``1``).

    Raises:
        ValueError: anything that is not an ifo-bench id.
    """
    task_of(env_id)
    return int(env_id.rsplit("-v", 1)[1])


ENV_IDS: tuple[str, ...] = tuple(
    get_env_id(task, obs_type) for obs_type in ("state", "pixels") for task in TASKS
)
#: Ids of old versions, still registered (``gym.make`` works) and valid in result files, whose
#: rows were archived when the version changed; no protocol runs them.
RETIRED_ENV_IDS: tuple[str, ...] = tuple(env_id for env_id in _REGISTRY if env_id not in ENV_IDS)
#: Every id a row may hold.
ALL_ENV_IDS: tuple[str, ...] = ENV_IDS + RETIRED_ENV_IDS


def register_envs() -> None:
    """Register every id of :data:`ALL_ENV_IDS`; calling it again changes nothing."""
    for name, (_, obs_type, entry_point) in _REGISTRY.items():
        if name not in gym.registry:
            gym.register(id=name, entry_point=entry_point, max_episode_steps=MAX_EPISODE_STEPS,
                         kwargs={"obs_type": obs_type})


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
