"""The agent interface: what an IfO agent is given and what it must return.

An agent is any object with a ``name``, a ``version`` and a method
``train(context: TrainContext) -> Policy``. It gets the task's env factory (every env it
makes shares one step budget, enforced), the state-only demonstrations, a seed and a
logger, and returns a policy: a callable ``obs -> action``. The evaluator, not the agent,
then measures that policy.

Agents plug in three ways (see :func:`resolve_agent`): by name through the
``ifo_bench.agents`` entry-point group, as ``module:Class``, or as a path to a ``.py`` file
that defines one agent class (or an ``AGENT`` object).
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import logging
import re
import time
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any, Callable, Protocol, runtime_checkable

import gymnasium as gym

from ifo_bench.demos import Trajectory, load_demos
from ifo_bench.rollout import Policy
from ifo_bench.snapshot import (RunSnapshots, SnapshotError, global_rng_states, load_wrapped_env_state,
                                set_global_rng_states, wrapped_env_state)

ENTRY_POINT_GROUP = "ifo_bench.agents"
#: What an agent's name and version may be: they name result files and go into CSV cells,
#: Markdown tables and the terminal, so letters, digits and ``. _ -`` only (and ``+`` in a
#: version), starting with a letter or digit (no ``=``: spreadsheet formulas), at most 64.
AGENT_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}")
AGENT_VERSION = re.compile(r"[A-Za-z0-9][A-Za-z0-9._+-]{0,63}")
#: What a learning-curve metric may be called (``context.record_progress(name=...)``).
METRIC_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,63}")


def check_agent_name(name: object, version: object) -> None:
    """Raise ``ValueError`` unless ``name`` and ``version`` follow :data:`AGENT_NAME` and
    :data:`AGENT_VERSION`."""
    for what, value, rule, example in (("name", name, AGENT_NAME, "my-agent"), ("version", version, AGENT_VERSION, "1.0")):
        if not isinstance(value, str) or not rule.fullmatch(value):
            raise ValueError(
                f"agent {what} {value!r} is not allowed: use 1-64 letters, digits, '.', '_' or '-'"
                f"{' or +' if what == 'version' else ''}, starting with a letter or digit (e.g. {example!r})"
            )


class BudgetExceeded(RuntimeError):
    """Raised by an env when the agent has used up its environment-step budget."""


class _StepCounter:
    def __init__(self, budget: int):
        self.budget = budget
        self.used = 0


class BudgetedEnv(gym.Wrapper):
    """Counts every ``step`` against a budget shared by all envs of one run."""

    def __init__(self, env: gym.Env, counter: _StepCounter):
        super().__init__(env)
        self._counter = counter

    def step(self, action):
        if self._counter.used >= self._counter.budget:
            raise BudgetExceeded(
                f"the environment-step budget of {self._counter.budget:,} steps is used up; "
                "an agent may not step its envs any further"
            )
        self._counter.used += 1
        return self.env.step(action)


@dataclass
class TrainContext:
    """Everything an agent gets for one run."""

    env_id: str
    task: str
    obs_type: str
    demos: list[Trajectory]
    seed: int
    budget: int
    logger: logging.Logger
    _counter: _StepCounter = field(repr=False, default=None)
    _expert_actions: bool = field(repr=False, default=False)
    #: Learning-curve points from :meth:`record_progress`; saved with the run's result.
    progress: list[dict[str, float]] = field(repr=False, default_factory=list)
    _start: float = field(repr=False, default_factory=time.perf_counter)
    _space_cache: tuple | None = field(repr=False, default=None)
    #: Called with each learning-curve point as it is recorded (the evaluator streams them).
    _on_progress: Any = field(repr=False, default=None)
    #: The run's snapshots (set by the evaluator; ``None``: this run takes none).
    _snapshots: RunSnapshots | None = field(repr=False, default=None)
    #: Times this run was resumed from a snapshot, and the training wall time of its earlier segments.
    resumes: int = field(default=0)
    _wall_before: float = field(repr=False, default=0.0)
    _steps_at_resume: int = field(repr=False, default=0)
    _envs: list = field(repr=False, default_factory=list)  # the budgeted envs made, in order
    _last_snapshot: float = field(repr=False, default_factory=time.perf_counter)

    def __post_init__(self):
        if self._counter is None:
            self._counter = _StepCounter(self.budget)

    def make_env(self, **kwargs: Any) -> gym.Env:
        """A new env of the task; its steps count against :attr:`budget`.

        Agents must make every env this way: the evaluator fails a run whose process took
        more env steps than its budgeted envs counted.
        """
        env = BudgetedEnv(gym.make(self.env_id, **kwargs), self._counter)
        self._envs.append(env)
        return env

    def make_vec_env(self, num_envs: int, **kwargs: Any) -> gym.vector.VectorEnv:
        """``num_envs`` budgeted envs in one synchronous vector env (each sub-step counts)."""
        return gym.vector.SyncVectorEnv([lambda: self.make_env(**kwargs) for _ in range(num_envs)])

    @property
    def observation_space(self) -> gym.spaces.Box:
        """The task's observation space (no env step is taken to get it)."""
        return self._spaces()[0]

    @property
    def action_space(self) -> gym.spaces.Box:
        """The task's action space: ``float32`` in [-1, 1], one entry per actuator."""
        return self._spaces()[1]

    def _spaces(self) -> tuple[gym.spaces.Box, gym.spaces.Box]:
        if self._space_cache is None:
            env = gym.make(self.env_id)
            self._space_cache = (env.observation_space, env.action_space)
            env.close()
        return self._space_cache

    @property
    def steps_used(self) -> int:
        """Env steps taken so far by this run's budgeted envs."""
        return self._counter.used

    @property
    def steps_left(self) -> int:
        """Env steps the run may still take; a step beyond raises :class:`BudgetExceeded`."""
        return self._counter.budget - self._counter.used

    @property
    def train_wall_time_s(self) -> float:
        """Training wall time so far, over every segment of a resumed run."""
        return self._wall_before + time.perf_counter() - self._start

    def record_progress(self, **metrics: float) -> None:
        """Add a learning-curve point at the current env-step count and wall time.

        Agents report e.g. ``train_return`` (the env return of their training episodes);
        the evaluator saves the points as the run's curve, adding its normalized score.
        """
        bad = [name for name in metrics if not METRIC_NAME.fullmatch(name)]
        if bad:
            raise ValueError(f"learning-curve metric name {bad[0]!r} is not allowed: use 1-64 letters, digits and '_', "
                             "starting with a letter (names become CSV headers and table columns)")
        point = {"env_steps": self.steps_used, "wall_time_s": round(self.train_wall_time_s, 3)}
        point.update({k: float(v) for k, v in metrics.items()})
        self.progress.append(point)
        if self._on_progress is not None:
            self._on_progress(point)

    # ------------------------------------------------------------ snapshots
    def restore_snapshot(self) -> Any | None:
        """Resume an interrupted run: call it once, after making the run's envs (the same
        number, in the same order, as before) and building the agent from scratch. Returns
        the agent state that the newest valid snapshot holds (what was passed to
        :meth:`checkpoint`), or ``None`` on a fresh run; the harness has then put back what
        it owns: each env's whole state (mid-episode, frame stacks included), the step
        count, the learning curve so far, the training wall time, and Python's, numpy's and
        torch's global RNGs. The agent restores the rest (networks, optimizers, its own
        generators and counters) from the returned state.
        """
        snapshots = self._snapshots
        if snapshots is None or snapshots.payload is None:
            return None
        harness, agent_state = snapshots.payload["harness"], snapshots.payload["agent"]
        snapshots.payload = None  # once
        if len(harness["envs"]) != len(self._envs):
            raise SnapshotError(f"the snapshot holds {len(harness['envs'])} envs, this run has made {len(self._envs)}: "
                                "make the same envs with context.make_env() before restore_snapshot()")
        for env, state in zip(self._envs, harness["envs"]):
            if state is not None:
                load_wrapped_env_state(env, state)
        self._counter.used = self._steps_at_resume = int(harness["steps_used"])
        self._wall_before, self._start = float(harness["train_wall_time_s"]), time.perf_counter()
        self.resumes = int(harness["resumes"]) + 1
        self.progress = [dict(point) for point in harness["progress"]]
        if self._on_progress is not None:  # the streamed partial curve starts again from these
            for point in self.progress:
                self._on_progress(point)
        set_global_rng_states(harness["rng"])
        self._last_snapshot = time.perf_counter()
        self.logger.info("resumed from %s at %d env steps (resume %d)", snapshots.path.name, self.steps_used, self.resumes)
        written_on = (snapshots.header or {}).get("counters", {}).get("cpu")
        if written_on and written_on != _cpu_model():
            self.logger.warning("resumed on another CPU (%s; the snapshot's: %s): the run is valid, but it will not repeat "
                                "bit for bit on either machine", _cpu_model(), written_on)
        return agent_state

    def checkpoint(self, state: Callable[[], Any]) -> bool:
        """Offer a snapshot at an iteration boundary: if the run takes snapshots and the
        interval (``ifo-bench evaluate --snapshot-minutes``, default 10) has passed since the
        last one, ``state()`` is called for the agent's part (anything ``torch.save`` can
        write: state dicts, generator states, arrays) and a snapshot is written with the
        harness's part. Returns whether one was written. The agent part cannot change the
        harness's: the step count, curve and wall time always come from the harness."""
        snapshots = self._snapshots
        if snapshots is None or time.perf_counter() - self._last_snapshot < snapshots.every_s:
            return False
        envs = [None if getattr(env.unwrapped, "_closed", False) else wrapped_env_state(env) for env in self._envs]
        train_wall = self.train_wall_time_s
        harness = {"envs": envs, "steps_used": self.steps_used, "train_wall_time_s": train_wall,
                   "progress": [dict(point) for point in self.progress], "resumes": self.resumes,
                   "rng": global_rng_states()}
        counters = {"steps_used": self.steps_used, "train_wall_time_s": round(train_wall, 3), "resumes": self.resumes,
                    "points": len(self.progress), "cpu": _cpu_model()}
        snapshots.save(counters, harness, state())
        self._last_snapshot = time.perf_counter()
        return True

    @property
    def steps_since_resume(self) -> int:
        """Env steps taken in this segment of the run (all of them on a fresh run)."""
        return self._counter.used - self._steps_at_resume

    def demos_with_actions(self) -> list[Trajectory]:
        """The demos with the expert's actions: only for agents that declare
        ``uses_expert_actions = True`` (GAIL, the paper's upper reference); their rows are
        marked in the results."""
        if not self._expert_actions:
            raise PermissionError(
                "this agent did not declare uses_expert_actions = True; IfO agents get state-only demos"
            )
        return load_demos(self.env_id, n=len(self.demos), with_actions=True)


def _cpu_model() -> str:
    from ifo_bench.demos import cpu_kind

    kind = cpu_kind()
    return f"{kind['model'] or kind['vendor']} ({kind['torch_cpu_capability']})"


@runtime_checkable
class Agent(Protocol):
    """The plug-in interface (a ``typing.Protocol``: no base class needed)."""

    name: str
    version: str

    def train(self, context: TrainContext) -> Policy: ...


# ---------------------------------------------------------------- resolution
def registered_agents() -> dict[str, Any]:
    """Entry points of the ``ifo_bench.agents`` group, by name (not loaded)."""
    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}


def _instantiate(obj: Any, origin: str):
    agent = obj() if inspect.isclass(obj) else obj
    if not isinstance(agent, Agent):
        raise TypeError(
            f"{origin} is not an ifo-bench agent: it needs attributes 'name' and 'version' and a method "
            "'train(context) -> policy' (see ifo_bench.agent.Agent)"
        )
    check_agent_name(agent.name, str(agent.version))  # results keep versions as text (1 -> "1")
    return agent


def _from_file(path: Path):
    spec = importlib.util.spec_from_file_location(f"ifo_bench_user_agent_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except SyntaxError as exc:
        raise ValueError(f"agent file {path} has a syntax error at line {exc.lineno}: {exc.msg}") from None
    if hasattr(module, "AGENT"):
        return _instantiate(module.AGENT, f"{path}:AGENT")
    classes = [
        obj
        for obj in vars(module).values()
        if inspect.isclass(obj) and obj.__module__ == module.__name__ and callable(getattr(obj, "train", None))
    ]
    if len(classes) != 1:
        raise ValueError(
            f"{path} defines {len(classes)} agent classes; define exactly one, or an object named AGENT"
        )
    return _instantiate(classes[0], f"{path}:{classes[0].__name__}")


def resolve_agent(spec: str) -> Agent:
    """Turn an agent spec into an agent instance.

    Args:
        spec: an entry-point name (``ifo-bench agents`` lists them), ``module:Class`` (or
            ``module:object``), or ``path/to/agent.py`` (one agent class, or an ``AGENT``).

    Returns:
        The agent, its ``name`` and ``version`` checked.

    Raises:
        LookupError: an unknown name or attribute (the message lists what there is).
        FileNotFoundError: a ``.py`` path that does not exist.
        ValueError: a file with no or several agent classes, or a bad name or version.
    """
    available = registered_agents()
    if spec in available:
        return _instantiate(available[spec].load(), f"entry point {spec!r}")
    if spec.endswith(".py"):
        path = Path(spec)
        if not path.exists():
            raise FileNotFoundError(f"agent file {spec} does not exist")
        return _from_file(path)
    if ":" in spec:
        module_name, _, attr = spec.partition(":")
        module = importlib.import_module(module_name)
        if not hasattr(module, attr):
            public = sorted(n for n, v in vars(module).items() if inspect.isclass(v) and not n.startswith("_"))
            raise LookupError(f"module {module_name} has no {attr!r}; its classes: {', '.join(public) or '(none)'}")
        return _instantiate(getattr(module, attr), spec)
    raise LookupError(
        f"unknown agent {spec!r}; available: {', '.join(sorted(available)) or '(none)'}; "
        "or pass module:Class or a path to a .py file"
    )
