"""The agent's side of the boundary: envs that are views of the harness's, and the link
that carries their calls to the harness process.

A :class:`HarnessEnv` is an ordinary Gymnasium env (wrappers, vector envs and RL libraries
take it as one), but it holds no simulator: ``reset``, ``step``, ``render`` and ``close``
are calls to the harness, which steps the task's env and returns what an agent may see.
"""

from __future__ import annotations

import builtins
import os
from typing import Any, cast

import gymnasium as gym
import numpy as np
from gymnasium.envs.registration import EnvSpec

from ifo_bench.harness import wire
from ifo_bench.harness.core import LINK_METHODS, BudgetExceeded, box_of
from ifo_bench.snapshot import SnapshotError


class HarnessEnv(gym.Env):
    """One of the run's envs, seen from the agent's side.

    Args:
        link: the harness (a :class:`~ifo_bench.harness.core.Harness` in this process, or
            a :class:`HarnessLink` to another).
        made: what ``link.make_env`` returned.
        on_step: called with the run's step count after each step.
    """

    def __init__(self, link: Any, made: dict[str, Any], env_id: str, on_step=None):
        self._link, self._index, self._on_step = link, made["index"], on_step
        self.observation_space = box_of(made["observation_space"])
        self.action_space = box_of(made["action_space"])
        self.render_mode = made["render_mode"]
        self.metadata = {"render_modes": ["rgb_array"], "render_fps": made["render_fps"]}
        self.spec = EnvSpec(id=env_id, entry_point=None, max_episode_steps=made["max_episode_steps"])

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        return self._link.reset(self._index, seed, options)

    def step(self, action):
        obs, reward, terminated, truncated, steps = self._link.step(self._index, action)
        if self._on_step is not None:
            self._on_step(steps)
        return obs, reward, terminated, truncated, {}

    def render(self):
        return self._link.render(self._index)

    def close(self):
        self._link.close(self._index)


def step_envs(envs: list[gym.Env], actions: list[Any]) -> list[tuple]:
    """``[env.step(action) for env, action in zip(envs, actions)]``, in one message pair
    when the envs are all the run's own (:class:`HarnessEnv` of one harness): what an agent
    that steps several envs at once calls to keep the boundary's cost small."""
    links = {id(env._link) for env in envs if type(env) is HarnessEnv}
    actions = [np.asarray(action) for action in actions]
    if (len(links) != 1 or any(type(env) is not HarnessEnv for env in envs)
            or len({(action.shape, action.dtype) for action in actions}) != 1):  # one stacked array or none
        return [env.step(action) for env, action in zip(envs, actions, strict=True)]
    ours = cast(list[HarnessEnv], envs)
    results = ours[0]._link.step_many([env._index for env in ours], actions)
    if ours[0]._on_step is not None:
        ours[0]._on_step(results[-1][4])
    return [(obs, reward, terminated, truncated, {}) for obs, reward, terminated, truncated, _ in results]


#: Exceptions that cross the boundary as themselves (others arrive as ``RuntimeError``).
_CROSSING = {cls.__name__: cls for cls in (BudgetExceeded, SnapshotError, ValueError, TypeError, PermissionError,
                                            KeyError, IndexError, RuntimeError, wire.WireError)}
_CROSSING.update({name: getattr(gym.error, name) for name in dir(gym.error)
                  if isinstance(getattr(gym.error, name), type) and issubclass(getattr(gym.error, name), Exception)})


def reraise(name: str, message: str) -> BaseException:
    """The exception the harness raised, rebuilt on the agent's side."""
    cls = _CROSSING.get(name) or (getattr(builtins, name, None) if name.endswith("Error") else None)
    if not (isinstance(cls, type) and issubclass(cls, Exception)):
        return RuntimeError(f"{name}: {message}")
    return cls(message)


_ELSEWHERE = ("the run's envs are stepped in the agent's own process, not in processes it starts (an AsyncVectorEnv's "
              "workers, a pool): use context.make_vec_env() for several envs")


class HarnessLink:
    """The harness's methods (:data:`~ifo_bench.harness.core.LINK_METHODS`), called across
    the boundary: one message each way per call."""

    def __init__(self, connection):
        self._connection, self._pid = connection, os.getpid()

    def _call(self, method: str, *args: Any) -> Any:
        self._check_process()
        self._connection.send_bytes(wire.encode([method, list(args)]))
        reply = wire.decode(self._connection.recv_bytes())
        if reply[0] == "error":
            raise reraise(reply[1], reply[2])
        return reply[1]

    def step(self, index: int, action: Any) -> tuple:
        """The hot path: one env step in the fixed binary layout."""
        return self._exchange(wire.encode_step(index, action), wire.STEPPED)

    def step_many(self, indices: list[int], actions: list[Any]) -> list[tuple]:
        """One step of several envs in one message pair."""
        return self._exchange(wire.encode_steps(indices, actions), wire.STEPPEDS)

    def _exchange(self, request: bytes, answer: bytes) -> Any:
        """Send a binary-layout request; its answer of kind ``answer``, or the harness's error raised."""
        self._check_process()
        self._connection.send_bytes(request)
        kind, reply = wire.decode_any(self._connection.recv_bytes())
        if kind == answer:
            return reply
        raise reraise(reply[1], reply[2]) if reply and reply[0] == "error" else wire.WireError("an unexpected reply")

    def _check_process(self) -> None:
        if os.getpid() != self._pid:  # a forked copy would garble the one connection
            raise RuntimeError(_ELSEWHERE)

    def __reduce__(self):
        raise TypeError(_ELSEWHERE)

    def __getattr__(self, method: str):
        if method not in LINK_METHODS:
            raise AttributeError(method)
        return lambda *args: self._call(method, *args)

