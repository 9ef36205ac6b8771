"""The step ledger: every env step of a run, in every process the run starts, counted.

While a run trains, ``IFO_BENCH_STEP_LEDGER`` names a folder of its own. Every ifo-bench env
step in a process that has the variable (the run's process and whatever it starts:
``AsyncVectorEnv`` workers, multiprocessing pools, subprocesses) adds one to that process's
8-byte slot file in the folder, through a shared memory map: a write to memory, cheap on
the hot path, and kept by the kernel even if the process is killed the next instant. The
evaluator sums the slots and fails a run whose envs took more steps than its budgeted envs
counted, so steps cannot hide in another process or in a lowered class counter.
"""

from __future__ import annotations

import mmap
import os
import struct
from pathlib import Path

LEDGER_ENV = "IFO_BENCH_STEP_LEDGER"
_SLOT = struct.Struct("<q")


class _Slot:
    """This process's count in the ledger folder ``folder``."""

    def __init__(self, folder: str):
        path = Path(folder) / f"{os.getpid()}.steps"
        with open(path, "a+b") as handle:  # "a+": never truncates a slot of an earlier process with this pid
            if os.fstat(handle.fileno()).st_size < _SLOT.size:
                handle.write(bytes(_SLOT.size))
                handle.flush()
            self.map = mmap.mmap(handle.fileno(), _SLOT.size)
        self.count = _SLOT.unpack_from(self.map)[0]

    def add(self) -> None:
        self.count += 1
        _SLOT.pack_into(self.map, 0, self.count)


_slot: _Slot | None = None
_looked = False  # whether this process has read LEDGER_ENV since it started, forked or (re)started a ledger
_paused = False


def count_step() -> None:
    """Record one env step (a no-op outside a run, or while paused in this process)."""
    global _slot, _looked
    if _slot is None:
        if _looked:
            return
        _looked = True
        folder = os.environ.get(LEDGER_ENV)
        if folder is None:
            return
        _slot = _Slot(folder)
    if not _paused:
        _slot.add()


def start(folder: str | os.PathLike) -> None:
    """Count this process's steps, and those of every process it starts from now on, in
    ``folder`` (through the environment variable, which child processes inherit)."""
    os.environ[LEDGER_ENV] = str(folder)
    _reset()


def stop() -> None:
    os.environ.pop(LEDGER_ENV, None)
    _reset()


def total(folder: str | os.PathLike) -> int:
    """All steps recorded in ``folder``, by every process."""
    return sum(_SLOT.unpack(path.read_bytes()[: _SLOT.size])[0] for path in Path(folder).glob("*.steps")
               if path.stat().st_size >= _SLOT.size)


def pause(paused: bool = True) -> None:
    """Stop (or resume) counting this process's steps: the evaluator's own evaluation
    episodes are outside the budget."""
    global _paused
    _paused = paused


def _reset() -> None:
    global _slot, _looked, _paused
    _slot, _looked, _paused = None, False, False


os.register_at_fork(after_in_child=_reset)  # a forked child counts in a slot of its own
