"""The boundary itself: the agent's code runs in a process of its own, which reaches the
harness only by messages (:mod:`ifo_bench.harness.wire`), and the harness process runs no
agent code.

Training: the agent process makes requests (``make_env``, ``step``, ...) and the harness
answers each from its :class:`~ifo_bench.harness.core.Harness`. Evaluation: the harness
steps eval envs the agent never sees and asks the agent process for each action.
"""

from __future__ import annotations

import io
import logging
import multiprocessing
import os
import sys
import time
import traceback
from pathlib import Path
from typing import Any

import numpy as np

from ifo_bench.harness import sandbox, wire
from ifo_bench.harness.core import LINK_METHODS, Harness, trajectory_of


class AgentFailed(RuntimeError):
    """The agent's code raised, or its process ended; ``line`` is the row's error, and
    ``trace`` the traceback from the agent's process."""

    def __init__(self, line: str, trace: str = ""):
        super().__init__(line)
        self.line, self.trace = line, trace


def _error_line(exc: BaseException) -> str:
    frames = traceback.extract_tb(exc.__traceback__)
    where = f" (at {Path(frames[-1].filename).name}:{frames[-1].lineno})" if frames else ""
    return f"{type(exc).__name__}: {exc}{where}"


def _send(connection, message: Any) -> None:
    connection.send_bytes(wire.encode(message))


def _agent_main(connection, agent_spec: str, setup: dict[str, Any]) -> None:
    """The agent process: sandbox itself, build the agent and its context, train, then
    answer the harness's ``act`` requests with the policy's actions."""
    _die_with_parent()
    _close_inherited_fds(keep=connection.fileno())
    try:
        setup["sandbox"] = sandbox.restrict(tuple(setup["writable"])) if setup["sandboxed"] else "none"
        sys.path[:] = setup["sys_path"]
        from ifo_bench.envs.bullet_env import BulletEnv

        BulletEnv.refused_here = ("an agent cannot make the task's envs itself: they live in the harness's process; make "
                                  "them with context.make_env() or context.make_vec_env() (an env of its own would be "
                                  "outside the budget and would show the agent the task's reward)")
        from ifo_bench.agent import TrainContext, resolve_agent
        from ifo_bench.harness.proxy import HarnessLink

        _seed_everything(setup["seed"])
        agent = resolve_agent(agent_spec)
        demos = [trajectory_of(d) for d in setup["demos"]]
        context = TrainContext(env_id=setup["env_id"], task=setup["task"], obs_type=setup["obs_type"], demos=demos,
                               seed=setup["seed"], budget=setup["budget"],
                               logger=logging.getLogger(setup["logger"]),
                               _expert_actions=setup["expert_actions"], _link=HarnessLink(connection))
        _send(connection, ["sandbox", setup["sandbox"]])
        policy = agent.train(context)
    except BaseException as exc:  # noqa: BLE001 - whatever the agent raised is the run's error
        _send(connection, ["failed", _error_line(exc), "".join(traceback.format_exception(exc))])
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
            _send(connection, ["failed", _error_line(exc), "".join(traceback.format_exception(exc))])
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


def _die_with_parent() -> None:
    try:
        import ctypes
        import signal

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


class AgentProcess:
    """The agent's process for one run, and the harness's end of its connection.

    Args:
        agent_spec: as for :func:`~ifo_bench.agent.resolve_agent` (resolved in the new process).
        setup: what the agent's :class:`~ifo_bench.agent.TrainContext` is built from.
    """

    def __init__(self, agent_spec: str, setup: dict[str, Any]):
        # fork where there is one: the new process starts at once with this one's modules (the
        # harness holds nothing yet that the agent must not see); spawn elsewhere
        methods = multiprocessing.get_all_start_methods()
        context = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
        self.connection, child = context.Pipe(duplex=True)
        self.process = context.Process(target=_agent_main, args=(child, agent_spec, setup), name="ifo-bench agent")
        self.process.start()
        child.close()
        self.sandbox = "none"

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
                        reply = wire.encode_steppeds(harness.step_many(*zip(*message)) if message else [])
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
            if kind == "sandbox":
                self.sandbox = str(message[1])
                continue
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


def agent_state_bytes(state: Any) -> bytes:
    """The agent's part of a snapshot as the bytes that cross the boundary (``torch.save``)."""
    import torch

    buffer = io.BytesIO()
    torch.save(state, buffer)
    return buffer.getvalue()


def agent_state_of(data: bytes) -> Any:
    """What :func:`agent_state_bytes` wrote (read in the agent's process only)."""
    import torch

    return torch.load(io.BytesIO(data), weights_only=False)
