"""Mid-run snapshots: what lets a killed training run resume where it stopped.

A snapshot has a harness part and an agent part. The harness part is what an agent must not
be able to forge or forget: the env-step count, the steps its ledger saw, the training wall
time used so far, the learning-curve points recorded, the number of resumes, every budgeted
env's whole state (:meth:`~ifo_bench.envs.bullet_env.BulletEnv.get_state` and its wrappers'
counters) and the process's global RNGs (Python, numpy, torch). The agent part is whatever
the agent passes to :meth:`~ifo_bench.agent.TrainContext.checkpoint`.

One file per run, ``results/<file>.snapshots/<run>.snapshot``::

    ifo-bench snapshot 1\\n
    {JSON header: the run's identity, the harness's counters, the payload's size, a sha256 of it all}\\n
    payload: torch.save of {"harness": ..., "agent": None}, then the agent's part as the bytes that
    crossed from its process (the header's ``agent_bytes``: their size), never pickled again; in
    snapshots without ``agent_bytes``, torch.save of {"harness": ..., "agent": ...}

written atomically (temporary file, fsync, rename) after the previous snapshot is kept as
``<run>.snapshot.prev``; the run's row replaces both. A snapshot is read only if its magic
line, size and sha256 are intact and its identity (agent, version, code hash, commit,
protocol, task, demos, seed, budget) is this run's; otherwise it is refused with a one-line
reason and the previous one, or a fresh start, is used.
"""

from __future__ import annotations

import glob
import hashlib
import importlib.util
import io
import json
import os
import random
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ifo_bench.fileio import atomic_write_bytes

MAGIC = b"ifo-bench snapshot 1\n"
#: pickle's protocol for snapshots (both parts): 5 writes bytes and arrays as they are. torch.save's
#: default, 2, writes them as latin-1 text, ~1.5x their size and ~6x at its peak: the 1.6 GB of frames
#: in a pixel BCO run's snapshot took ~16 GB, and two such runs side by side were killed for memory.
PICKLE_PROTOCOL = 5
#: Gymnasium wrapper attributes that are episode state (``gym.make`` adds these wrappers).
_WRAPPER_STATE = ("_elapsed_steps", "_has_reset")


class SnapshotError(ValueError):
    """A snapshot that cannot be used; the message says why in one line."""


@dataclass(frozen=True)
class RunIdentity:
    """What a snapshot must match to be resumed: the same agent code and the same run."""

    agent: str
    agent_version: str
    code_sha256: str
    git_commit: str
    protocol: str
    env_id: str
    n_demos: int
    seed: int
    budget: int
    settings_sha256: str = ""


def snapshot_path(results_path: Path, run_name: str) -> Path:
    """Where a run's snapshot lives: ``results/x.csv`` -> ``results/x.snapshots/<run>.snapshot``."""
    results_path = Path(results_path)
    return results_path.with_name(results_path.stem + ".snapshots") / f"{run_name}.snapshot"


def previous_path(path: Path) -> Path:
    """Where the snapshot before the newest is kept (``<run>.snapshot.prev``)."""
    return path.with_name(path.name + ".prev")


# ---------------------------------------------------------------- envs and RNGs
def wrapped_env_state(env: Any) -> dict[str, Any]:
    """An env's whole state: the base env's :meth:`get_state` and its wrappers' counters."""
    wrappers, layer = [], env
    while hasattr(layer, "env"):
        wrappers.append({k: getattr(layer, k) for k in _WRAPPER_STATE if hasattr(layer, k)})
        layer = layer.env
    return {"wrappers": wrappers, "env": layer.get_state()}


def load_wrapped_env_state(env: Any, state: dict[str, Any]) -> None:
    """Put ``env`` (made the same way) in a state from :func:`wrapped_env_state`."""
    layer = env
    for saved in state["wrappers"]:
        if not hasattr(layer, "env"):
            raise SnapshotError("the env has fewer wrappers than the snapshot's; make it with context.make_env()")
        for name, value in saved.items():
            setattr(layer, name, value)
        layer = layer.env
    layer.set_state(state["env"])


def global_rng_states() -> dict[str, Any]:
    """The states of Python's, numpy's and torch's global random generators."""
    import torch

    return {"python": random.getstate(), "numpy": np.random.get_state(), "torch": torch.get_rng_state()}


def set_global_rng_states(states: dict[str, Any]) -> None:
    """Restore what :func:`global_rng_states` gave."""
    import torch

    random.setstate(states["python"])
    np.random.set_state(states["numpy"])
    torch.set_rng_state(states["torch"])


# ---------------------------------------------------------------- the file
def serialized(obj: Any) -> io.BytesIO:
    """``torch.save`` of ``obj`` (at :data:`PICKLE_PROTOCOL`) into a fresh buffer."""
    import torch

    buffer = io.BytesIO()
    torch.save(obj, buffer, pickle_protocol=PICKLE_PROTOCOL)
    return buffer


def write_snapshot(path: Path, identity: RunIdentity, counters: dict[str, Any], payload: dict[str, Any]) -> int:
    """Write a snapshot of ``payload`` (``{"harness": ..., "agent": ...}``) atomically,
    keeping the one before it; returns its size in bytes. An agent part that is bytes (as it
    crossed from the agent's process) is written as it is after the pickled harness part,
    never pickled again; the parts are written and hashed where they lie, never joined."""
    agent = payload["agent"]
    raw = isinstance(agent, (bytes, bytearray, memoryview))
    parts = [serialized({**payload, "agent": None} if raw else payload).getbuffer()]
    header: dict[str, Any] = {"identity": asdict(identity), "counters": counters}
    if raw:
        parts.append(memoryview(agent))
        header["agent_bytes"] = parts[1].nbytes
    header["payload_bytes"] = sum(part.nbytes for part in parts)
    header["sha256"] = _digest(header, *parts)
    head = MAGIC + json.dumps(header, sort_keys=True).encode() + b"\n"
    path = Path(path)
    if path.exists():
        os.replace(path, previous_path(path))  # a kill now leaves the previous one to resume from
    atomic_write_bytes(path, head, *parts)
    return len(head) + header["payload_bytes"]


def _split(path: Path) -> tuple[dict, memoryview]:
    try:
        blob = Path(path).read_bytes()
    except OSError as exc:
        raise SnapshotError(f"snapshot {path} cannot be read ({exc.strerror})") from None
    if not blob.startswith(MAGIC):
        raise SnapshotError(f"{path} is not an ifo-bench snapshot (no '{MAGIC.decode().strip()}' line)")
    end = blob.find(b"\n", len(MAGIC))
    data = memoryview(blob)[end + 1:]  # the payload stays where it was read, uncopied
    try:
        header = json.loads(blob[len(MAGIC):end]) if end >= 0 else None
    except (json.JSONDecodeError, UnicodeDecodeError):
        header = None
    if not isinstance(header, dict) or not {"identity", "counters", "sha256", "payload_bytes"} <= set(header):
        raise SnapshotError(f"snapshot {path} has a corrupt header")
    if len(data) != header["payload_bytes"]:
        raise SnapshotError(f"snapshot {path} is truncated ({len(data):,} of {header['payload_bytes']:,} bytes)")
    if _digest({k: v for k, v in header.items() if k != "sha256"}, data) != header["sha256"]:
        raise SnapshotError(f"snapshot {path} is corrupt or was modified (its sha256 does not match its contents)")
    return header, data


def _digest(header: dict, *payload: bytes | memoryview) -> str:
    """The sha256 over the header (less the digest itself) and the payload's parts."""
    digest = hashlib.sha256(json.dumps(header, sort_keys=True).encode() + b"\n")
    for part in payload:
        digest.update(part)
    return digest.hexdigest()


def _check_identity(path: Path, header: dict, identity: RunIdentity) -> None:
    saved = header["identity"]
    for name, value in asdict(identity).items():
        if saved.get(name) != value:
            raise SnapshotError(f"snapshot {path} is of another run or code: its {name} is {saved.get(name)!r}, "
                                f"this run's {value!r}")


def read_header(path: Path, identity: RunIdentity) -> dict:
    """The header of a valid snapshot of this run (raises :class:`SnapshotError`)."""
    header = snapshot_header(path)
    _check_identity(path, header, identity)
    return header


def read_snapshot(path: Path, identity: RunIdentity) -> tuple[dict, Any]:
    """``(header, payload)`` of a valid snapshot of this run (raises :class:`SnapshotError`).
    The payload is unpickled only after its sha256 and identity are checked."""
    import torch

    header, data = _split(path)
    _check_identity(path, header, identity)
    agent_bytes = header.get("agent_bytes")  # the agent's part, as it is, after the pickled rest
    if agent_bytes is not None and not (isinstance(agent_bytes, int) and 0 <= agent_bytes <= len(data)):
        raise SnapshotError(f"snapshot {path} has a corrupt header")
    pickled = data if agent_bytes is None else data[:len(data) - agent_bytes]
    try:
        payload = torch.load(io.BytesIO(pickled), map_location="cpu", weights_only=False)
    except Exception as exc:  # a payload that passed its digest but does not load: another torch, say
        raise SnapshotError(f"snapshot {path} does not load ({type(exc).__name__}: {exc})") from None
    if not isinstance(payload, dict) or set(payload) != {"harness", "agent"}:
        raise SnapshotError(f"snapshot {path} does not hold a harness and an agent part")
    if agent_bytes is not None:
        payload["agent"] = bytes(data[len(data) - agent_bytes:])
    return header, payload


def snapshot_header(path: Path) -> dict:
    """The header (``identity``, ``counters``) of the valid snapshot at ``path``, whatever run it
    is of (raises :class:`SnapshotError`): for listings and status, never for resuming a run."""
    return _split(path)[0]


def snapshot_steps(path: Path) -> int:
    """Env steps behind the newest valid snapshot at ``path`` (or the one before it), whatever
    run it is of; 0 where there is none (how far an unfinished run has got, for a status)."""
    for candidate in (Path(path), previous_path(Path(path))):
        try:
            return int(snapshot_header(candidate)["counters"]["steps_used"])
        except (SnapshotError, KeyError, TypeError, ValueError):
            continue
    return 0


def newest_snapshot(path: Path, identity: RunIdentity) -> tuple[dict | None, Any, list[str]]:
    """The newest valid snapshot of this run: ``(header, payload, notes)``, trying the
    snapshot and then the one before it; ``(None, None, notes)`` if neither is usable, with
    one note per refusal saying why and what is used instead."""
    notes: list[str] = []
    candidates = [p for p in (Path(path), previous_path(Path(path))) if p.exists()]
    for i, candidate in enumerate(candidates):
        try:
            header, payload = read_snapshot(candidate, identity)
            return header, payload, notes
        except SnapshotError as exc:
            fallback = "the previous snapshot" if i + 1 < len(candidates) else "a fresh start"
            notes.append(f"{exc}; resuming from {fallback} instead")
    return None, None, notes


def remove_snapshots(path: Path) -> None:
    """Delete a run's snapshots (once its row is written), and the temporary files of
    snapshot writes that a kill interrupted (``<run>.snapshot.*.tmp``)."""
    for candidate in (Path(path), previous_path(Path(path))):
        candidate.unlink(missing_ok=True)
        for leftover in candidate.parent.glob(f"{glob.escape(candidate.name)}.*.tmp"):
            leftover.unlink(missing_ok=True)
    try:
        Path(path).parent.rmdir()  # the folder goes with its last snapshot
    except OSError:
        pass


# ---------------------------------------------------------------- the agent's code
def reports_settings(agent: Any) -> bool:
    """Whether an agent reports its settings per task (a ``settings(env_id)`` method): its
    rows then record them apart (``settings_sha256``), and its code hash leaves them out."""
    return callable(getattr(agent, "settings", None))


def code_sha256(agent: Any) -> str:
    """A hash of the code that makes an agent's runs: every ``.py`` file of the top-level
    package that defines its class (the reference agents: all of ``agents/``), or its one
    file; and the package's ``.toml`` and ``.json`` files, unless the agent reports its
    settings (:func:`reports_settings`: the reference agents' ``configs/`` are their settings,
    which each row records for its own task, so that one task's change leaves the others')."""
    cls = type(agent)
    return code_sha256_of(cls.__module__, Path(cls.train.__code__.co_filename), with_data=not reports_settings(agent))


def code_sha256_of(module: str, train_file: Path, *, with_data: bool = True) -> str:
    """:func:`code_sha256` of an agent class defined in ``module`` whose ``train`` is in
    ``train_file``, found without importing either (the harness's way: it never imports
    an agent; ``importlib.util.find_spec`` locates a package without running it);
    ``with_data``: the package's ``.toml`` and ``.json`` files too.

    Raises:
        ValueError: ``module``'s package cannot be found, or ``train_file`` is no ``.py`` file.
    """
    if "." not in module:  # a module of its own, or an agent file: that one file
        source = Path(train_file).resolve()
        if source.suffix != ".py" or not source.is_file():
            raise ValueError(f"the agent's code is not in a .py file ({train_file})")
        root, files = source.parent, [source]
    else:
        top = module.partition(".")[0]
        try:
            spec = importlib.util.find_spec(top)
        except (ImportError, ValueError) as exc:
            raise ValueError(f"cannot find the agent's package {top!r}: {exc}") from None
        if spec is None or not spec.submodule_search_locations:
            raise ValueError(f"cannot find the agent's package {top!r}")
        root = Path(next(iter(spec.submodule_search_locations))).resolve()
        return package_files_sha256(root, (".py", ".toml", ".json") if with_data else (".py",))
    return _files_sha256(root, files)


def package_files_sha256(root: Path, suffixes: tuple[str, ...]) -> str:
    """A hash of a package folder's files that end in ``suffixes`` (their paths within it
    and their bytes; ``__pycache__`` left out)."""
    root = Path(root)
    return _files_sha256(root, sorted(p for p in root.rglob("*") if p.suffix in suffixes
                                      and "__pycache__" not in p.parts))


def _files_sha256(root: Path, files: list[Path]) -> str:
    digest = hashlib.sha256()
    for file in files:
        digest.update(str(file.relative_to(root)).encode() + b"\0" + file.read_bytes() + b"\0")
    return digest.hexdigest()


class RunSnapshots:
    """One run's snapshots as the harness keeps them: the newest valid one found when the
    run starts (``header``/``payload``, ``None`` for a fresh start; ``notes`` say what was
    refused), and the writes of this segment (their count, seconds and last size)."""

    def __init__(self, path: Path, identity: RunIdentity, every_s: float):
        self.path, self.identity, self.every_s = Path(path), identity, float(every_s)
        self.header, self.payload, self.notes = newest_snapshot(self.path, identity)
        self.written, self.seconds, self.last_bytes = 0, 0.0, 0

    def save(self, counters: dict[str, Any], harness: dict[str, Any], agent: Any) -> None:
        import time

        start = time.perf_counter()
        self.last_bytes = write_snapshot(self.path, self.identity, counters, {"harness": harness, "agent": agent})
        self.written += 1
        self.seconds += time.perf_counter() - start
