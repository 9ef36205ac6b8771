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
import numbers
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import gymnasium as gym

from ifo_bench.demos import Trajectory, cpu_kind_label
from ifo_bench.harness.core import BudgetExceeded as BudgetExceeded  # an agent's step past its budget raises it
from ifo_bench.harness.core import Harness, box_of, trajectory_of
from ifo_bench.harness.proxy import HarnessEnv
from ifo_bench.harness.server import agent_state_bytes, agent_state_of
from ifo_bench.rollout import Policy
from ifo_bench.snapshot import RunSnapshots, global_rng_states, set_global_rng_states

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
    for what, value, rule, example in (
        ("name", name, AGENT_NAME, "my-agent"),
        ("version", version, AGENT_VERSION, "1.0"),
    ):
        if not isinstance(value, str) or not rule.fullmatch(value):
            raise ValueError(
                f"agent {what} {value!r} is not allowed: use 1-64 letters, digits, '.', '_' or '-'"
                f"{' or +' if what == 'version' else ''}, starting with a letter or digit (e.g. {example!r})"
            )


@dataclass(init=False)
class TrainContext:
    """Everything an agent gets for one run.

    In a run (``ifo-bench evaluate``) the harness makes it, and the agent's code runs in a
    process of its own: this context reaches the harness's process by messages, its envs are
    views of the harness's (:class:`~ifo_bench.harness.proxy.HarnessEnv`), whose observations
    are the task's, whose reward is a constant (the true one for agents that declare
    ``uses_env_reward``) and whose ``info`` is empty. Made by hand (tests, scripts,
    benchmarks), it runs a harness in this process; the keyword-only arguments then stand in
    for what a run decides from the agent's declarations and the command line.

    Args:
        env_id: the task's id, e.g. ``"IfO/Hopper-v0"``; :attr:`task` and :attr:`obs_type`
            follow from it.
        demos: the demonstrations (state-only: ``actions`` and ``rewards`` are ``None``).
        seed: the run's seed.
        budget: the env steps the run may take (> 0).
        logger: where the agent logs (default: the ``ifo_bench.agent`` logger).
        env_reward: give the agent the task's true reward (an agent's ``uses_env_reward``).
        expert_actions: allow :meth:`demos_with_actions` (an agent's ``uses_expert_actions``).
        snapshots: the run's snapshots (``None``: the run takes none).
        on_progress: called with each learning-curve point as it is recorded.

    Raises:
        ValueError: an unknown ``env_id``, a budget that is no positive integer, a seed that
            is no integer.
    """

    env_id: str
    demos: list[Trajectory]
    seed: int
    budget: int
    logger: logging.Logger
    task: str = field(init=False)
    obs_type: str = field(init=False)
    #: Times this run was resumed from a snapshot.
    resumes: int = field(init=False, default=0)
    _expert_actions: bool = field(init=False, repr=False)
    #: The harness: a :class:`~ifo_bench.harness.core.Harness` here, or a link to one.
    _link: Any = field(init=False, repr=False)
    _steps_used: int = field(init=False, repr=False)
    _space_cache: tuple[gym.spaces.Box, gym.spaces.Box] | None = field(init=False, repr=False)

    def __init__(self, env_id: str, demos: list[Trajectory], seed: int, budget: int,
                 logger: logging.Logger | None = None, *, env_reward: bool = False, expert_actions: bool = False,
                 snapshots: RunSnapshots | None = None, on_progress: Callable[[dict], None] | None = None):
        self._validated(env_id, demos, seed, budget, logger, expert_actions)
        self._link = Harness(env_id, self.budget, env_reward=env_reward, expert_actions=expert_actions,
                             snapshots=snapshots, on_progress=on_progress, logger=self.logger)
        self._spaces()

    @classmethod
    def over_link(cls, link: Any, *, env_id: str, demos: list[Trajectory], seed: int, budget: int,
                  logger: logging.Logger, expert_actions: bool) -> TrainContext:
        """The harness's way: a context whose harness is ``link`` (in another process)."""
        context = cls.__new__(cls)
        context._validated(env_id, demos, seed, budget, logger, expert_actions)
        context._link = link
        context._spaces()
        return context

    def _validated(self, env_id: str, demos: list[Trajectory], seed: int, budget: int,
                   logger: logging.Logger | None, expert_actions: bool) -> None:
        from ifo_bench.envs.registration import ALL_ENV_IDS, ENV_IDS, obs_type_of, task_of

        if env_id not in ALL_ENV_IDS:
            raise ValueError(f"unknown task {env_id!r}; the tasks: {', '.join(ENV_IDS)}")
        if isinstance(budget, bool) or not isinstance(budget, numbers.Integral) or budget <= 0:
            raise ValueError(f"budget must be a positive number of env steps, not {budget!r}")
        if isinstance(seed, bool) or not isinstance(seed, numbers.Integral):
            raise ValueError(f"seed must be an integer, not {seed!r}")
        self.env_id, self.task, self.obs_type = env_id, task_of(env_id), obs_type_of(env_id)
        self.demos, self.seed, self.budget = demos, int(seed), int(budget)
        self.logger = logger or logging.getLogger("ifo_bench.agent")
        self.resumes, self._expert_actions, self._steps_used, self._space_cache = 0, bool(expert_actions), 0, None

    def _counted(self, steps: int) -> None:
        self._steps_used = steps

    def make_env(self, **kwargs: Any) -> gym.Env:
        """A new env of the task; its steps count against :attr:`budget`.

        Only keyword arguments that leave the task as it is pass (``render_mode``); an env
        made any other way is not the run's, and its steps fail the run.
        """
        return HarnessEnv(self._link, self._link.make_env(kwargs), self.env_id, self._counted)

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
        if self._space_cache is None:  # asked once (a policy may ask after training, when the link is closed)
            spaces = self._link.spaces()
            self._space_cache = (box_of(spaces["observation_space"]), box_of(spaces["action_space"]))
        return self._space_cache

    @property
    def steps_used(self) -> int:
        """Env steps taken so far by this run's envs."""
        return self._steps_used

    @property
    def steps_left(self) -> int:
        """Env steps the run may still take; a step beyond raises :class:`BudgetExceeded`."""
        return self.budget - self._steps_used

    @property
    def train_wall_time_s(self) -> float:
        """Training wall time so far, over every segment of a resumed run."""
        return self._link.train_wall_time_s()

    @property
    def progress(self) -> list[dict[str, float]]:
        """The learning curve so far (the harness's: it writes ``env_steps``, ``wall_time_s``
        and ``train_return``)."""
        return self._link.progress()

    def record_progress(self, **metrics: float) -> None:
        """Add a learning-curve point at the current env-step count and wall time.

        The harness adds ``train_return``, the mean true return of the training episodes
        that ended since the last point; the agent adds what it tracks (losses, its learned
        reward). A metric named like a harness column is kept as ``agent_<name>``.
        """
        bad = [name for name in metrics if not METRIC_NAME.fullmatch(name)]
        if bad:
            raise ValueError(f"learning-curve metric name {bad[0]!r} is not allowed: use 1-64 letters, digits and '_', "
                             "starting with a letter (names become CSV headers and table columns)")
        self._link.record_progress({k: float(v) for k, v in metrics.items()})

    # ------------------------------------------------------------ snapshots
    @property
    def resuming(self) -> bool:
        """Whether :meth:`restore_snapshot` will resume this run from a snapshot (``False`` on a
        fresh run, and once it has): an agent may skip work whose result its snapshot holds, such
        as a fit it made before its first snapshot (TCN's embedding). The fresh run's computation
        must not depend on it: the two paths meet at :meth:`restore_snapshot`."""
        return bool(self._link.resuming())

    def restore_snapshot(self) -> Any | None:
        """Resume an interrupted run: call it once, after making the run's envs (the same
        number, in the same order, as before) and building the agent from scratch. Returns
        the agent state that the newest valid snapshot holds (what was passed to
        :meth:`checkpoint`), or ``None`` on a fresh run; the harness has then put back what
        it owns: each env's whole state (mid-episode, frame stacks included), the step
        count, the learning curve so far and the training wall time; this process's
        Python, numpy and torch global RNGs are put back too. The agent restores the rest
        (networks, optimizers, its own generators and counters) from the returned state.
        """
        restored = self._link.restore()
        if restored is None:
            return None
        saved = agent_state_of(restored["agent"])
        set_global_rng_states(saved["rng"])
        self._steps_used, self.resumes = int(restored["steps_used"]), int(restored["resumes"])
        written_on = restored.get("cpu")
        if written_on and written_on != cpu_kind_label():
            self.logger.warning(
                "resumed on another CPU (%s; the snapshot's: %s): the run is valid, but it will not repeat "
                "bit for bit on either machine",
                cpu_kind_label(),
                written_on,
            )
        return saved["agent"]

    def checkpoint(self, state: Callable[[], Any]) -> bool:
        """Offer a snapshot at an iteration boundary: if the run takes snapshots and the
        interval (``ifo-bench evaluate --snapshot-minutes``, default 10) has passed since the
        last one, ``state()`` is called for the agent's part (anything ``torch.save`` can
        write: state dicts, generator states, arrays) and a snapshot is written with the
        harness's part. Returns whether one was written. The agent part cannot change the
        harness's: the step count, curve and wall time always come from the harness."""
        if not self._link.checkpoint_due():
            return False
        self._link.save_checkpoint(agent_state_bytes({"agent": state(), "rng": global_rng_states()}), cpu_kind_label())
        return True

    def demos_with_actions(self) -> list[Trajectory]:
        """The demos with the expert's actions: only for agents that declare
        ``uses_expert_actions = True`` (GAIL, the paper's upper reference); their rows are
        marked in the results."""
        if not self._expert_actions:
            raise PermissionError(
                "this agent did not declare uses_expert_actions = True; IfO agents get state-only demos"
            )
        return [trajectory_of(d) for d in self._link.demos_with_actions(len(self.demos))]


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


#: Reference lines that are not plug-ins but whose names are reserved all the same.
RESERVED_LINES = {"rl-env-reward": "ifo_bench_agents.reinforcement:EnvRewardRL",
                  "rl-env-reward-ppo": "ifo_bench_agents.reinforcement:EnvRewardPPO"}


def reserved_names() -> dict[str, str]:
    """Agent names that only one class may use (``module:Class``): the registered agents
    (the reference agents and baselines among them) and the reference lines."""
    return {**RESERVED_LINES, **{name: ep.value for name, ep in registered_agents().items()}}


def check_reserved(agent: Any) -> None:
    """Refuse an agent that takes a reserved name (:func:`reserved_names`) without being the
    class it belongs to: its rows would be taken for the reference agent's."""
    owner = reserved_names().get(agent.name)
    cls = type(agent)
    if owner is not None and owner != f"{cls.__module__}:{cls.__qualname__}":
        raise ValueError(f"the agent name {agent.name!r} is reserved for {owner}; give your agent a name of its own "
                         f"(e.g. 'my-{agent.name}')")


def _instantiate(obj: Any, origin: str):
    agent = obj() if inspect.isclass(obj) else obj
    if not isinstance(agent, Agent):
        raise TypeError(
            f"{origin} is not an ifo-bench agent: it needs attributes 'name' and 'version' and a method "
            "'train(context) -> policy' (see ifo_bench.agent.Agent)"
        )
    check_agent_name(agent.name, str(agent.version))  # results keep versions as text (1 -> "1")
    check_reserved(agent)
    return agent


def _from_file(path: Path):
    spec = importlib.util.spec_from_file_location(f"ifo_bench_user_agent_{path.stem}", path)
    if spec is None or spec.loader is None:
        raise ValueError(f"agent file {path} cannot be loaded as a Python module (is it a .py file?)")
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
