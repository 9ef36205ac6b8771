"""The boundary itself: the agent's code runs in a process of its own, which reaches the
harness only by messages (:mod:`ifo_bench.harness.wire`), and the harness process runs no
agent code.

Start: the agent process resolves the agent (importing its code there and nowhere else:
code that runs when a module is imported is agent code too) and tells the harness what it
declared (:class:`AgentInfo`); the harness then sends what the run's context is built from.
Training: the agent process makes requests (``make_env``, ``step``, ...) and the harness
answers each from its :class:`~ifo_bench.harness.core.Harness`. Evaluation: the harness
steps eval envs the agent never sees and asks the agent process for each action.
"""

from __future__ import annotations

import io
import logging
import os
import sys
import tempfile
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ifo_bench import processes
from ifo_bench.harness import sandbox, wire
from ifo_bench.harness.core import LINK_METHODS, Harness, trajectory_of


class AgentFailed(RuntimeError):
    """The agent's code raised, or its process ended; ``line`` is the row's error, and
    ``trace`` the traceback from the agent's process."""

    def __init__(self, line: str, trace: str = ""):
        super().__init__(line)
        self.line, self.trace = line, trace
        self.exception: BaseException | None = None  # the agent's exception, rebuilt, where it raised one


def _error_line(exc: BaseException) -> str:
    frames = traceback.extract_tb(exc.__traceback__)
    where = f" (at {Path(frames[-1].filename).name}:{frames[-1].lineno})" if frames else ""
    return f"{type(exc).__name__}: {exc}{where}"


def _send(connection, message: Any) -> None:
    connection.send_bytes(wire.encode(message))


@dataclass(frozen=True)
class AgentInfo:
    """What the harness knows of an agent: what it declares, as its own process resolved it.

    The harness reads it from the agent's process instead of importing the agent. A false
    declaration gains nothing: the flags decide what the agent gets (an agent that says
    ``uses_env_reward`` gets the reward, and its rows say so) and the name is checked again
    at ``submit``.
    """

    name: str
    version: str
    uses_expert_actions: bool
    uses_env_reward: bool
    code_sha256: str
    #: env id -> the hash of the settings the agent reports for it (empty: it reports none)
    settings_sha256: dict[str, str] = field(default_factory=dict)

    @staticmethod
    def message_of(agent: Any) -> dict[str, Any]:
        """What the agent's process says of a resolved agent: its declarations, where its
        code is (the harness hashes the code itself: the agent's process may not read all of
        it) and, if it reports them, its settings for each task it has settings for."""
        from ifo_bench.envs.registration import ALL_ENV_IDS
        from ifo_bench.snapshot import reports_settings

        cls = type(agent)
        reports = reports_settings(agent)
        settings: dict[str, Any] = {}
        if reports:
            for env_id in ALL_ENV_IDS:
                try:
                    settings[env_id] = agent.settings(env_id)
                except Exception:  # noqa: BLE001 - a task it has no settings for; a run there fails as it would
                    continue
        return {"name": str(agent.name), "version": str(agent.version), **declared_flags(agent),
                "module": cls.__module__, "train_file": cls.train.__code__.co_filename,
                "reports_settings": reports, "settings": settings}

    @classmethod
    def from_message(cls, message: Any) -> AgentInfo:
        """The info of what the agent's process sent (:meth:`message_of`), checked."""
        from ifo_bench.agent import check_agent_name
        from ifo_bench.identity import settings_sha256
        from ifo_bench.snapshot import code_sha256_of

        types = {"name": str, "version": str, "uses_expert_actions": bool, "uses_env_reward": bool, "module": str,
                 "train_file": str, "reports_settings": bool, "settings": dict}
        if not isinstance(message, dict) or not all(isinstance(message.get(k), t) for k, t in types.items()):
            raise AgentFailed("the agent's process described the agent in a malformed message")
        try:
            check_agent_name(message["name"], message["version"])
            code = code_sha256_of(message["module"], Path(message["train_file"]),
                                  with_data=not message["reports_settings"])
            settings = {str(env_id): settings_sha256(value) for env_id, value in message["settings"].items()}
        except (ValueError, OSError) as exc:
            raise AgentFailed(str(exc)) from None
        return cls(name=message["name"], version=message["version"], uses_expert_actions=message["uses_expert_actions"],
                   uses_env_reward=message["uses_env_reward"], code_sha256=code, settings_sha256=settings)

    def flags(self) -> dict[str, bool]:
        """What the agent declares it reads beyond state-only demos, as its rows record it."""
        return declared_flags(self)


def declared_flags(agent: Any) -> dict[str, bool]:
    """What an agent (or its :class:`AgentInfo`) declares it reads beyond state-only demos, as
    its rows record it: the one place these declarations are read."""
    return {"uses_expert_actions": bool(getattr(agent, "uses_expert_actions", False)),
            "uses_env_reward": bool(getattr(agent, "uses_env_reward", False))}


def _failure(exc: BaseException) -> list:
    """The message that reports an exception of the agent's code: the row's line, the
    traceback, and the exception's type and text (re-raised as such where the harness
    only asked what the agent is)."""
    return ["failed", _error_line(exc), "".join(traceback.format_exception(exc)), type(exc).__name__, str(exc)]


def _agent_main(connection, agent_spec: str, start: dict[str, Any]) -> None:
    """The agent process: sandbox itself, resolve the agent and say what it is, build its
    context from the harness's setup, train, then answer the harness's ``act`` requests
    with the policy's actions."""
    processes.die_with_parent()
    _close_inherited_fds(keep=connection.fileno())
    try:
        writable = tuple(start["writable"])
        if start["scratch"]:
            os.makedirs(start["scratch"], exist_ok=True)
            os.environ["TMPDIR"] = start["scratch"]
            tempfile.tempdir = None  # tempfile reads TMPDIR again
            writable += (start["scratch"],)
        sandbox_held = sandbox.restrict(writable) if start["sandboxed"] else "none"
        sys.path[:] = start["sys_path"]
        from ifo_bench.envs.bullet_env import BulletEnv

        BulletEnv.refused_here = (
            "an agent cannot make the task's envs itself: they live in the harness's process; make "
            "them with context.make_env() or context.make_vec_env() (an env of its own would be "
            "outside the budget and would show the agent the task's reward)"
        )
        from ifo_bench.agent import TrainContext, resolve_agent
        from ifo_bench.harness.proxy import HarnessLink

        _seed_everything(start["seed"])
        agent = resolve_agent(agent_spec)
        _send(connection, ["described", AgentInfo.message_of(agent), sandbox_held])
        form, setup = wire.decode_any(connection.recv_bytes())
        if form != wire.GENERAL or not isinstance(setup, list) or setup[:1] != ["setup"]:
            os._exit(0)  # "end": the harness only asked what the agent is, or will not run it
        setup = setup[1]
        demos = [trajectory_of(d) for d in setup["demos"]]
        context = TrainContext.over_link(HarnessLink(connection), env_id=setup["env_id"], demos=demos,
                                         seed=start["seed"], budget=setup["budget"],
                                         logger=logging.getLogger(setup["logger"]),
                                         expert_actions=setup["expert_actions"])
        policy = agent.train(context)
    except BaseException as exc:  # noqa: BLE001 - whatever the agent raised is the run's error
        _send(connection, _failure(exc))
        os._exit(0)
    _send(connection, ["trained"])
    while True:
        try:
            kind, request = wire.decode_any(connection.recv_bytes())
        except EOFError:
            os._exit(0)
        if kind != wire.ARRAY:  # "end"
            os._exit(0)
        try:
            connection.send_bytes(wire.encode_array(np.asarray(policy(request))))
        except BaseException as exc:  # noqa: BLE001
            _send(connection, _failure(exc))
            os._exit(0)


def _close_inherited_fds(keep: int) -> None:
    """Close what the fork handed down beyond stdio and the agent's connection: the run's
    pipe to its sweep above all, on which forged rows could otherwise be sent."""
    try:
        fds = [int(fd) for fd in os.listdir("/proc/self/fd")]
    except OSError:  # no /proc: close what a process usually has open
        fds = list(range(3, 256))
    for fd in fds:
        if fd > 2 and fd != keep:
            try:
                os.close(fd)
            except OSError:
                pass


def _seed_everything(seed: int) -> None:
    import random

    random.seed(seed)
    np.random.seed(seed)
    import torch

    torch.manual_seed(seed)


class AgentProcess:
    """The agent's process for one run, and the harness's end of its connection.

    Args:
        agent_spec: as for :func:`~ifo_bench.agent.resolve_agent` (resolved in the new process).
        seed: the run's seed (Python's, NumPy's and torch's generators are seeded with it
            before the agent is resolved).
        sandboxed: restrict the process (:mod:`ifo_bench.harness.sandbox`).
        writable: folders the sandboxed process may write to besides the temporary ones.
        scratch: the process's own temporary folder (made if missing, writable; ``TMPDIR``
            and :mod:`tempfile` point there), so that temporary files have a place where a
            temporary folder holds protected paths (a checkout in ``/tmp``) and only
            ``writable`` is open.

    Start it before the run loads anything the agent must not see (envs, demos, experts):
    it is a fork of this process. Then :meth:`describe`, :meth:`start_training` and
    :meth:`serve_training`, or :meth:`end` after :meth:`describe` to only ask what it is.
    """

    def __init__(self, agent_spec: str, *, seed: int = 0, sandboxed: bool = True, writable: tuple[str, ...] = (),
                 scratch: str | None = None):
        context = processes.start_context()  # a forked agent sees this process's memory: it holds nothing yet
        self.connection, child = context.Pipe(duplex=True)
        start = {"seed": int(seed), "sandboxed": bool(sandboxed), "writable": [str(w) for w in writable],
                 "scratch": None if scratch is None else str(scratch), "sys_path": list(sys.path)}
        self.process = context.Process(target=_agent_main, args=(child, agent_spec, start), name="ifo-bench agent")
        self.process.start()
        child.close()
        self.sandbox = "none"

    def describe(self, timeout_s: float | None = None) -> AgentInfo:
        """What the agent is (:class:`AgentInfo`); :class:`AgentFailed` if resolving it
        failed (``exception`` then holds the agent process's exception, rebuilt) or took
        longer than ``timeout_s`` (``None``: no limit; a run's own limit covers it)."""
        if timeout_s is not None and not self.connection.poll(timeout_s):
            self.process.kill()
            raise AgentFailed(f"resolving the agent (importing its code) took more than {timeout_s:.0f} s")
        form, message = self._receive()
        if form == wire.GENERAL and isinstance(message, list) and message[:1] == ["described"] and len(message) == 3:
            self.sandbox = str(message[2])
            return AgentInfo.from_message(message[1])
        if form == wire.GENERAL and isinstance(message, list) and message[:1] == ["failed"] and len(message) == 5:
            from ifo_bench.harness.proxy import reraise

            failure = AgentFailed(str(message[1]), str(message[2]))
            failure.exception = reraise(str(message[3]), str(message[4]))
            raise failure
        raise AgentFailed("the agent's process sent a message out of place")

    def start_training(self, setup: dict[str, Any]) -> None:
        """Send what the agent's context is built from (its demos as the agent may see them)."""
        self._reply(["setup", setup])

    def _reply(self, message: Any) -> None:
        self._reply_bytes(wire.encode(message))

    def _reply_bytes(self, data: bytes) -> None:
        try:
            self.connection.send_bytes(data)
        except OSError:
            raise AgentFailed(f"the agent's process closed its connection (exit code {self._exit_code()})") from None

    def _exit_code(self) -> int | None:
        """The agent process's exit code, waiting up to 5 s for it to end (its end of the
        multiprocessing sentinel is closed, so ``join`` cannot be trusted to wait)."""
        deadline = time.monotonic() + 5
        while self.process.exitcode is None and time.monotonic() < deadline:
            time.sleep(0.02)
        return self.process.exitcode

    def _receive(self) -> tuple[bytes, Any]:
        try:
            return wire.decode_any(self.connection.recv_bytes())
        except (EOFError, OSError):  # ConnectionResetError among them
            raise AgentFailed(f"the agent's process ended without a word (exit code {self._exit_code()}): it "
                              "crashed, was killed (out of memory?) or called os._exit") from None
        except wire.WireError as exc:
            raise AgentFailed(f"the agent's process sent what is not a message: {exc}") from None

    def serve_training(self, harness: Harness) -> None:
        """Answer the agent's requests until it has trained; :class:`AgentFailed` if it failed."""
        while True:
            form, message = self._receive()
            if form in (wire.STEP, wire.STEPS):  # the hot path: one env's step, or a vector step
                try:
                    if form == wire.STEP:
                        reply = wire.encode_stepped(*harness.step(*message))
                    else:
                        indices, actions = [i for i, _ in message], [a for _, a in message]
                        reply = wire.encode_steppeds(harness.step_many(indices, actions))
                except Exception as exc:  # noqa: BLE001 - the agent gets the error, the harness goes on
                    reply = wire.encode(["error", type(exc).__name__, str(exc)])
                self._reply_bytes(reply)
                continue
            if form != wire.GENERAL or not isinstance(message, list) or not message:
                raise AgentFailed("the agent's process sent a message out of place")
            kind = message[0]
            if kind == "trained":
                return
            if kind == "failed":
                raise AgentFailed(str(message[1]), str(message[2]))
            method, args = message if len(message) == 2 else (None, None)
            if method not in LINK_METHODS or not isinstance(args, list):
                self._reply(["error", "ValueError", f"no harness method {method!r}"])
                continue
            try:
                result = ["ok", getattr(harness, method)(*args)]
            except Exception as exc:  # noqa: BLE001 - the agent gets the error, the harness goes on
                result = ["error", type(exc).__name__, str(exc)]
            self._reply(result)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The trained policy's action on ``obs``, computed in the agent's process."""
        self._reply_bytes(wire.encode_array(np.asarray(obs)))
        while True:
            form, reply = self._receive()
            if form == wire.ARRAY:
                return reply
            if form == wire.GENERAL and isinstance(reply, list) and reply and reply[0] == "failed":
                raise AgentFailed(str(reply[1]), str(reply[2]))
            if form in (wire.STEP, wire.STEPS) or (form == wire.GENERAL and isinstance(reply, list) and reply
                                     and reply[0] in LINK_METHODS):  # the policy reaching for the harness
                what = "step" if form == wire.STEP else reply[0]
                self._reply(["error", "RuntimeError", f"a policy under evaluation cannot call {what}: the run's "
                             "envs, curve and snapshots are closed once train() has returned"])
                continue
            raise AgentFailed("the agent's process answered an action request with something else")

    def end(self) -> None:
        """Stop the agent's process (and wait for it)."""
        try:
            _send(self.connection, ["end"])
        except OSError:
            pass
        self.connection.close()
        deadline = time.monotonic() + 2
        while self.process.is_alive() and time.monotonic() < deadline:
            time.sleep(0.01)
        if self.process.is_alive():
            self.process.kill()
        self.process.join()


#: How long :func:`describe_agent` waits for an agent to be imported and resolved.
DESCRIBE_TIMEOUT_S = 300.0


def describe_agent(agent_spec: str, *, sandboxed: bool = True) -> AgentInfo:
    """What an agent is, resolved in a process of its own (sandboxed as its runs would
    be): the harness's processes never import an agent's code.

    Raises:
        The exception that resolving the agent raised (``LookupError`` for an unknown
        name, ``FileNotFoundError``, ``ValueError`` for a bad name or version, ...), or
        :class:`AgentFailed` for anything else.
    """
    process = AgentProcess(agent_spec, sandboxed=sandboxed and not reads_experts(agent_spec))
    try:
        return process.describe(timeout_s=DESCRIBE_TIMEOUT_S)
    except AgentFailed as failure:
        raise (failure.exception if failure.exception is not None else failure) from None
    finally:
        process.end()


def reads_experts(agent_spec: str) -> bool:
    """Whether the spec names the built-in ``expert`` baseline, the one agent that runs the
    frozen expert (its process may read the expert files): told from the spec, without
    importing anything."""
    from ifo_bench.agent import registered_agents

    entry = registered_agents().get(agent_spec)
    return (entry.value if entry is not None else agent_spec) == "ifo_bench.baselines:ExpertAgent"


def agent_state_bytes(state: Any) -> bytes:
    """The agent's part of a snapshot as the bytes that cross the boundary (``torch.save``)."""
    from ifo_bench.snapshot import serialized

    return serialized(state).getvalue()


def agent_state_of(data: bytes) -> Any:
    """What :func:`agent_state_bytes` wrote (read in the agent's process only)."""
    import torch

    return torch.load(io.BytesIO(data), weights_only=False)
