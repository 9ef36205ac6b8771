"""The harness side of a run: the task's envs, their step budget, the true returns of the
training episodes, the learning curve, the wall time and the snapshots.

An agent reaches a :class:`Harness` only through its methods named in :data:`LINK_METHODS`
(in a run: as messages from the agent process; in a :class:`~ifo_bench.agent.TrainContext`
made by hand: by direct calls), and what they return is what an IfO agent may see: the
observation, a constant reward (the true one for agents that declare ``uses_env_reward``),
``terminated``/``truncated`` and nothing else.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from ifo_bench.demos import Trajectory, cpu_kind_label, load_demos
from ifo_bench.snapshot import RunSnapshots, SnapshotError, load_wrapped_env_state, wrapped_env_state

#: What an IfO agent's env returns as the reward of every step: a constant carries no
#: information about the task, and 0.0 keeps any sum of rewards at 0 (an RL library that
#: reads it learns nothing from it instead of something misleading).
MASKED_REWARD = 0.0
#: ``make_env`` keyword arguments an agent may pass, with the values allowed: none changes
#: the task (``obs_type``, ``frame_size``, ``max_episode_steps``... would).
ALLOWED_ENV_KWARGS = {"render_mode": (None, "rgb_array")}
#: Curve columns the harness writes; an agent's metric of the same name is kept as ``agent_<name>``.
HARNESS_METRICS = ("env_steps", "wall_time_s", "train_return")
#: The harness methods an agent may call (the agent process's requests).
LINK_METHODS = ("make_env", "reset", "step", "step_many", "close", "render", "spaces", "record_progress", "progress",
                "train_wall_time_s", "checkpoint_due", "save_checkpoint", "resuming", "restore", "demos_with_actions")


class BudgetExceeded(RuntimeError):
    """Raised by an env when the agent has used up its environment-step budget."""


def space_description(space: gym.Space) -> dict[str, Any]:
    """A ``Box`` as plain data (it crosses the boundary as such)."""
    if not isinstance(space, gym.spaces.Box):
        raise TypeError(f"the tasks' spaces are Boxes, not {type(space).__name__}")
    return {"low": space.low, "high": space.high, "dtype": np.dtype(space.dtype).str}


def box_of(description: dict[str, Any]) -> gym.spaces.Box:
    """The ``Box`` that :func:`space_description` described."""
    return gym.spaces.Box(low=description["low"], high=description["high"], dtype=np.dtype(description["dtype"]))


def stripped(demo: Trajectory, with_actions: bool) -> dict[str, Any]:
    """A demo as an agent gets it: no rewards, actions only on request."""
    return {"seed": demo.seed, "observations": demo.observations, "terminated": demo.terminated,
            "truncated": demo.truncated, "actions": demo.actions if with_actions else None}


def trajectory_of(demo: dict[str, Any]) -> Trajectory:
    """The :class:`~ifo_bench.demos.Trajectory` that :func:`stripped` described (no rewards)."""
    return Trajectory(seed=demo["seed"], observations=demo["observations"], rewards=None,
                      terminated=demo["terminated"], truncated=demo["truncated"], actions=demo["actions"])


class Harness:
    """One run's harness state (see the module's docstring).

    Args:
        env_id: the task.
        budget: the env steps all of the run's envs may take together.
        env_reward: give the agent the true reward (agents that declare ``uses_env_reward``).
        expert_actions: let the agent have the demos' actions (``uses_expert_actions``).
        snapshots: the run's snapshots (``None``: it takes none).
        on_progress: called with each learning-curve point as it is recorded.
        logger: where resumes are logged.
    """

    def __init__(self, env_id: str, budget: int, *, env_reward: bool = False, expert_actions: bool = False,
                 snapshots: RunSnapshots | None = None, on_progress: Callable[[dict], None] | None = None,
                 logger: logging.Logger | None = None):
        self.env_id, self.budget = env_id, int(budget)
        self.env_reward, self.expert_actions = env_reward, expert_actions
        self.snapshots, self.on_progress = snapshots, on_progress
        self.logger = logger or logging.getLogger("ifo_bench.harness")
        self.envs: list[gym.Env] = []
        self.used = 0
        self.running: list[float] = []  # the true return so far of each env's episode
        self.finished: list[float] = []  # true returns of the training episodes ended since the last point
        self.points: list[dict[str, float]] = []
        self.resumes, self.steps_at_resume = 0, 0
        self.earlier_cpu_kinds: list[str] = []  # what the run's segments before its snapshot trained on
        self.wall_before, self.start = 0.0, time.perf_counter()
        self.last_snapshot = time.perf_counter()
        self._spaces: dict | None = None

    # ------------------------------------------------------------ envs
    def make_env(self, kwargs: dict[str, Any]) -> dict[str, Any]:
        """Make an env of the task; returns its index and what its proxy needs."""
        for key, value in kwargs.items():
            if key not in ALLOWED_ENV_KWARGS or value not in ALLOWED_ENV_KWARGS[key]:
                allowed = ", ".join(f"{k} in {v}" for k, v in ALLOWED_ENV_KWARGS.items())
                raise ValueError(f"make_env({key}={value!r}) would change the task; an agent's envs are the task's own "
                                 f"(allowed: {allowed})")
        env = gym.make(self.env_id, **kwargs)
        self.envs.append(env)
        self.running.append(0.0)
        return {"index": len(self.envs) - 1, "observation_space": space_description(env.observation_space),
                "action_space": space_description(env.action_space), "render_mode": env.render_mode,
                "max_episode_steps": env.spec.max_episode_steps if env.spec else None,
                "render_fps": env.metadata.get("render_fps")}

    def _env(self, index: int) -> gym.Env:
        if not isinstance(index, int) or not 0 <= index < len(self.envs):
            raise ValueError(f"no env {index!r} in this run")
        return self.envs[index]

    def reset(self, index: int, seed: int | None = None, options: dict | None = None) -> tuple:
        obs, _ = self._env(index).reset(seed=seed, options=options)
        self.running[index] = 0.0  # an episode cut by a reset is not a finished one
        return obs, {}

    def step(self, index: int, action: Any) -> tuple:
        """One env step, counted against the budget; returns ``(obs, reward, terminated,
        truncated, steps_used)``, the reward masked unless the agent reads the true one."""
        env = self._env(index)
        if self.used >= self.budget:
            raise BudgetExceeded(f"the environment-step budget of {self.budget:,} steps is used up; "
                                 "an agent may not step its envs any further")
        obs, reward, terminated, truncated, _ = env.step(action)  # info stays here: positions, reward terms, state
        self.used += 1
        self.running[index] += float(reward)
        if terminated or truncated:
            self.finished.append(float(self.running[index]))
            self.running[index] = 0.0
        return obs, (float(reward) if self.env_reward else MASKED_REWARD), bool(terminated), bool(truncated), self.used

    def step_many(self, indices: list[int], actions: list[Any]) -> list[tuple]:
        """One :meth:`step` of each env named, in order (one message for a vector step)."""
        if len(indices) != len(actions):
            raise ValueError(f"a vector step names {len(indices)} envs and carries {len(actions)} actions: "
                             "give one action per env")
        return [self.step(index, action) for index, action in zip(indices, actions, strict=True)]

    def close(self, index: int) -> None:
        self._env(index).close()

    def render(self, index: int) -> Any:
        return self._env(index).render()

    def spaces(self) -> dict[str, Any]:
        """The task's observation and action spaces (no env is stepped)."""
        if self._spaces is None:
            env = gym.make(self.env_id)
            self._spaces = {"observation_space": space_description(env.observation_space),
                            "action_space": space_description(env.action_space)}
            env.close()
        return self._spaces

    def close_all(self) -> None:
        for env in self.envs:
            env.close()

    # ------------------------------------------------------------ the curve
    def train_wall_time_s(self) -> float:
        """Training wall time so far, over every segment of a resumed run."""
        return self.wall_before + time.perf_counter() - self.start

    @property
    def steps_since_resume(self) -> int:
        return self.used - self.steps_at_resume

    def record_progress(self, metrics: dict[str, float]) -> dict[str, float]:
        """Add a curve point: the harness's step count, wall time and the mean true return of
        the training episodes ended since the last point (``train_return``), then the agent's
        metrics (one named like a harness column is kept as ``agent_<name>``)."""
        point = {"env_steps": self.used, "wall_time_s": round(self.train_wall_time_s(), 3)}
        if self.finished:
            point["train_return"] = float(np.mean(self.finished))
            self.finished = []
        for name, value in metrics.items():
            point[f"agent_{name}" if name in HARNESS_METRICS else name] = float(value)
        self.points.append(point)
        if self.on_progress is not None:
            self.on_progress(point)
        return point

    def progress(self) -> list[dict[str, float]]:
        return [dict(point) for point in self.points]

    # ------------------------------------------------------------ snapshots
    def checkpoint_due(self) -> bool:
        """Whether a snapshot is due now (the run takes them and the interval has passed)."""
        return self.snapshots is not None and time.perf_counter() - self.last_snapshot >= self.snapshots.every_s

    def save_checkpoint(self, agent_state: bytes, cpu: str) -> None:
        """Write a snapshot: the harness's part and the agent's (bytes the harness never reads)."""
        if not isinstance(agent_state, bytes):
            raise TypeError("the agent's part of a snapshot crosses as bytes")
        envs = [None if getattr(env.unwrapped, "_closed", False) else wrapped_env_state(env) for env in self.envs]
        wall = self.train_wall_time_s()
        harness = {"envs": envs, "steps_used": self.used, "train_wall_time_s": wall, "progress": self.progress(),
                   "resumes": self.resumes, "running": list(self.running), "finished": list(self.finished),
                   "cpu_kinds": self.cpu_kinds()}
        counters = {"steps_used": self.used, "train_wall_time_s": round(wall, 3), "resumes": self.resumes,
                    "points": len(self.points), "cpu": cpu}
        if self.snapshots is None:
            raise RuntimeError("this run takes no snapshots (checkpoint_due() says so)")
        self.snapshots.save(counters, harness, agent_state)
        self.last_snapshot = time.perf_counter()

    def resuming(self) -> bool:
        """Whether this run goes on from a snapshot: a valid one waits for :meth:`restore` (known
        before any env is made, so that an agent can skip work whose result the snapshot holds)."""
        return self.snapshots is not None and self.snapshots.payload is not None

    def restore(self) -> dict[str, Any] | None:
        """Put back the harness's part of the newest valid snapshot (once); returns the
        agent's part and the counters, or ``None`` on a fresh run."""
        snapshots = self.snapshots
        if snapshots is None or snapshots.payload is None:
            return None
        harness, agent_state = snapshots.payload["harness"], snapshots.payload["agent"]
        snapshots.payload = None
        if len(harness["envs"]) != len(self.envs):
            raise SnapshotError(f"the snapshot holds {len(harness['envs'])} envs, this run has made {len(self.envs)}: "
                                "make the same envs with context.make_env() before restore_snapshot()")
        for env, state in zip(self.envs, harness["envs"], strict=True):
            if state is not None:
                load_wrapped_env_state(env, state)
        self.used = self.steps_at_resume = int(harness["steps_used"])
        # this segment's clock runs on from its start: what the agent did before restoring (building
        # its networks, making its envs, any work it repeats) is part of the run's training time
        self.wall_before = float(harness["train_wall_time_s"])
        self.resumes = int(harness["resumes"]) + 1
        self.running, self.finished = list(harness["running"]), list(harness["finished"])
        written_on = (snapshots.header or {}).get("counters", {}).get("cpu")
        # snapshots from before the harness kept the list name the CPU of their last segment only
        self.earlier_cpu_kinds = list(harness.get("cpu_kinds") or ([written_on] if written_on else []))
        self.points = [dict(point) for point in harness["progress"]]
        if self.on_progress is not None:  # the streamed partial curve starts again from these
            for point in self.points:
                self.on_progress(point)
        self.last_snapshot = time.perf_counter()
        self.logger.info("resumed from %s at %d env steps (resume %d)", snapshots.path.name, self.used, self.resumes)
        return {"agent": agent_state, "steps_used": self.used, "resumes": self.resumes, "cpu": written_on}

    def cpu_kinds(self) -> list[str]:
        """The kinds of CPU the run has trained on, in order
        (:func:`~ifo_bench.demos.cpu_kind_label`): more than one where it resumed on another
        kind, and then no machine repeats it bit for bit."""
        here = cpu_kind_label()
        return self.earlier_cpu_kinds if self.earlier_cpu_kinds[-1:] == [here] else [*self.earlier_cpu_kinds, here]

    # ------------------------------------------------------------ data
    def demos_with_actions(self, n: int) -> list[dict[str, Any]]:
        """The demos with the expert's actions, for agents that declared ``uses_expert_actions``."""
        if not self.expert_actions:
            raise PermissionError("this agent did not declare uses_expert_actions = True; IfO agents get state-only "
                                  "demos")
        return [stripped(demo, with_actions=True) for demo in load_demos(self.env_id, n_demos=n, with_actions=True)]
