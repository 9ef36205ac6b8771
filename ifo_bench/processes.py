"""Processes that a run starts, and the guarantees around them: each one dies with the
process that started it, a run's process ends everything below it (its agent's processes,
in sessions of their own too) when the run ends, and a pool gives each run a fresh
process with a wall-clock limit, turning a process that dies, hangs or overruns into a
failure that the caller records. Linux gives the strongest guarantees (``prctl``,
``/proc``); elsewhere the helpers that need them do nothing.
"""

from __future__ import annotations

import itertools
import multiprocessing
import os
import signal
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Set
from multiprocessing.context import ForkContext, SpawnContext
from typing import Any

_PR_SET_PDEATHSIG = 1
_PR_SET_CHILD_SUBREAPER = 36


def _prctl(option: int, value: int) -> None:
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(option, value)
    except (OSError, AttributeError):  # no Linux libc
        pass


def die_with_parent() -> None:
    """Linux: have the kernel SIGKILL this process when the one that started it dies (say
    by kill -9), so that no orphan trains on unseen; elsewhere a no-op."""
    _prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)


def adopt_orphans() -> None:
    """Linux: make this process the reaper of its orphaned descendants (a child that
    double-forks or starts a session of its own stays below it), so that they can be ended
    with it; elsewhere a no-op."""
    _prctl(_PR_SET_CHILD_SUBREAPER, 1)


def descendants() -> set[int]:
    """Every process below this one (read from /proc; elsewhere none can be read)."""
    parents = {}
    try:
        entries = [e for e in os.listdir("/proc") if e.isdigit()]
    except OSError:
        return set()
    for entry in entries:
        try:
            with open(f"/proc/{entry}/stat") as f:
                parents[int(entry)] = int(f.read().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
    below, frontier = set(), {os.getpid()}
    while frontier:
        frontier = {pid for pid, parent in parents.items() if parent in frontier and pid not in below}
        below |= frontier
    return below


def end_descendants(spare: Set[int] = frozenset()) -> None:
    """SIGKILL every process below this one but ``spare``, and reap those that are its children."""
    ended = descendants() - set(spare)
    for pid in ended:
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass
    deadline = time.monotonic() + 2.0  # a process stuck in the kernel is left to be reaped later
    waiting = set(ended)
    while waiting and time.monotonic() < deadline:
        for pid in list(waiting):
            try:
                if os.waitpid(pid, os.WNOHANG)[0] == 0:
                    continue
            except (ChildProcessError, OSError):  # not this process's child (its own parent reaps it)
                pass
            waiting.discard(pid)
        if waiting:
            time.sleep(0.01)


def start_context() -> ForkContext | SpawnContext:
    """How a child process starts: ``fork`` where there is one (it starts at once, with this
    process's modules and settings), except in a process that runs Ray (a driver after
    ``ray.init``, a Ray worker): its native threads leave a forked child that crashes (seen:
    SIGSEGV while it imported an agent); ``spawn`` there and where there is no fork."""
    ray = sys.modules.get("ray")
    in_ray = ray is not None and callable(getattr(ray, "is_initialized", None)) and ray.is_initialized()
    if "fork" in multiprocessing.get_all_start_methods() and not in_ray:
        return multiprocessing.get_context("fork")
    return multiprocessing.get_context("spawn")


def timed_out(limit: float) -> str:
    """The failure of a run stopped at its wall-clock limit (a local process's or a Ray task's)."""
    return (f"timed out after {limit:.0f} s (the run's wall-clock limit, less its earlier segments' if it resumed; "
            "raise it with --time-limit)")


#: ``target(connection, run)``, called in the run's process: it sends ``("point", point)`` as
#: often as it likes, then ``("result", result)`` once.
Target = Callable[[Any, tuple], None]


def run_isolated(runs: Iterable[tuple], workers: int, target: Target, *, limit_of: Callable[[tuple], float],
                 record: Callable[[dict], None], failed: Callable[[tuple, str, float], dict],
                 on_point: Callable[[tuple, dict], None] | None = None,
                 on_exit: Callable[[int], None] | None = None, name: Callable[[tuple], str] = str) -> None:
    """Call ``target`` on each run of ``runs`` (its arguments) in a fresh process, ``workers`` at a time.

    ``record`` gets each run's result, or ``failed(run, why, started)`` (``started``: its
    ``time.monotonic()``) where the process died, sent nothing, or ran past ``limit_of(run)``
    seconds (taken when it starts); ``on_point(run, point)`` gets the points as they come;
    ``on_exit(pid)`` is called after each run's process is gone (killed ones included).
    ``runs`` is read lazily, one run as each ends. On an error of this process's own
    (Ctrl-C included) every run's process is killed before it propagates.
    """
    context = start_context()
    queue: Iterator[tuple] = iter(runs)
    running: dict = {}  # sentinel -> (process, receiving end, run, started, limit)

    def start(run: tuple) -> None:
        limit = limit_of(run)
        receive, send = context.Pipe(duplex=False)
        process = context.Process(target=target, args=(send, run), name=name(run))
        process.start()
        send.close()
        running[process.sentinel] = (process, receive, run, time.monotonic(), limit)

    try:
        for run in itertools.islice(queue, workers):
            start(run)
        _drain(queue, running, start, record, failed, on_point, on_exit)
    except BaseException:  # Ctrl-C or an error of this process's own: no run outlives it
        for process, receive, *_ in running.values():
            process.kill()
            process.join()
            receive.close()
            if on_exit is not None:
                on_exit(process.pid)
        raise


def _drain(queue, running: dict, start, record, failed, on_point, on_exit) -> None:
    """:func:`run_isolated`'s loop: collect the running runs' points and results, fail the
    ones that die or overrun, and start the next run as each ends, until none is left."""
    from multiprocessing.connection import wait as wait_for

    while running:
        now = time.monotonic()
        deadline = min(started + limit for _, _, _, started, limit in running.values())
        ready = set(wait_for([*running, *(r for _, r, _, _, _ in running.values())], timeout=max(0.0, deadline - now)))
        for sentinel, (process, receive, run, started, limit) in list(running.items()):
            result, ended = None, sentinel in ready
            if receive in ready:
                try:
                    while result is None and receive.poll():
                        kind, payload = receive.recv()
                        if kind == "result":
                            result = payload
                        elif on_point is not None:
                            on_point(run, payload)
                except (EOFError, OSError):  # the process is gone without (the rest of) its message
                    ended = True
            if result is not None or ended:
                process.join(timeout=30)
                if result is None:
                    code = process.exitcode
                    why = (
                        f"killed by signal {-code} (out of memory, or killed from outside)"
                        if code is not None and code < 0
                        else f"exit code {code}"
                    )
                    result = failed(run, f"the run's process ended without a result ({why})", started)
            elif time.monotonic() - started >= limit:
                process.kill()
                process.join()
                result = failed(run, timed_out(limit), started)
            else:
                continue
            receive.close()
            if on_exit is not None:
                on_exit(process.pid)  # a process killed or stopped could not clean up after itself
            del running[sentinel]
            record(result)
            for run in itertools.islice(queue, 1):
                start(run)
