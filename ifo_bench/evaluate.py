"""Running the protocol: one run per (task, demo count, seed), resumable, in parallel.

Each finished run becomes one row in the output CSV, written atomically as soon as the run
ends: a sweep killed at any point (even ``kill -9``) keeps every finished row and leaves no
half-written one, and the same command resumes where it stopped (finished runs, failed
ones included, are skipped; ``retry_failed`` re-runs the failed ones).
"""

from __future__ import annotations

import datetime as dt
import glob
import itertools
import logging
import os
import platform
import shutil
import subprocess
import tempfile
import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

import ifo_bench
from ifo_bench import processes
from ifo_bench.agent import Agent
from ifo_bench.curves import append_point, curve_bytes, curve_name, partial_curve_path, write_curve
from ifo_bench.demos import load_demos
from ifo_bench.envs import ledger
from ifo_bench.envs.bullet_env import BulletEnv
from ifo_bench.envs.registration import obs_type_of, task_of
from ifo_bench.fileio import atomic_write_bytes
from ifo_bench.harness.core import BudgetExceeded, Harness, stripped
from ifo_bench.harness.server import AgentFailed, AgentInfo, AgentProcess, declared_flags, describe_agent, reads_experts
from ifo_bench.identity import Computations, Identity, settings_sha256
from ifo_bench.protocol import get_protocol
from ifo_bench.results import KEY, append_row, claim_run, live_claims, process_exists, read_results
from ifo_bench.rollout import policy_returns
from ifo_bench.run_digest import DIGEST_COLUMN, run_digest
from ifo_bench.scoring import normalized_score
from ifo_bench.snapshot import (
    RunIdentity,
    RunSnapshots,
    SnapshotError,
    code_sha256,
    read_header,
    remove_snapshots,
    reports_settings,
    snapshot_path,
)

#: Default minimum wall time between two snapshots of a run (``--snapshot-minutes``).
SNAPSHOT_EVERY_S = 600.0


def head_commit() -> str:
    """HEAD of the git checkout we run in, with ``-dirty`` if the code that makes the result
    (``ifo_bench/`` and ``agents/``) has uncommitted changes."""
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5)
        if head.returncode != 0:
            return ""
        status = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", "ifo_bench", "agents"],
                                capture_output=True, text=True, timeout=5)
        return head.stdout.strip() + ("-dirty" if status.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return ""


def machine_label(cpu_kinds: Sequence[str] = ()) -> str:
    """``host (Linux x86_64, CPU, N CPUs)``: CPU is the kind a run trained on
    (:func:`~ifo_bench.demos.cpu_kind_label`: ``AMD EPYC (AVX512)``), or the kinds joined by
    `` then `` where it resumed on another; whether a re-run can repeat a row bit for bit
    (``ifo-bench reproduce``). Without ``cpu_kinds``: this machine's."""
    from ifo_bench.demos import cpu_kind_label

    kinds = " then ".join(cpu_kinds) if cpu_kinds else cpu_kind_label()
    return f"{platform.node()} ({platform.system()} {platform.machine()}, {kinds}, {os.cpu_count()} CPUs)"


def _base_row(agent: str, version: str, protocol_name: str, env_id: str, n_demos: int, seed: int) -> dict:
    """A run's row before it runs: its key, the protocol's budget, provenance."""
    protocol = get_protocol(protocol_name)
    return {
        "agent": agent, "agent_version": version, "protocol": protocol_name, "env_id": env_id,
        "task": task_of(env_id), "obs_type": obs_type_of(env_id), "n_demos": n_demos, "seed": seed,
        "budget": protocol.budget(env_id), "eval_episodes": protocol.eval_episodes,
        "ifo_bench_version": ifo_bench.__version__, "git_commit": head_commit(),
        "date": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"), "machine": machine_label(),
        "env_steps": 0, "error": "", "resumes": 0, "sandbox": "",
    }


def run_identity(agent: Agent | AgentInfo, protocol_name: str, env_id: str, n_demos: int, seed: int, git_commit: str,
                 code: str | None = None) -> RunIdentity:
    """What a snapshot of this run must match: the agent's code (``code``: its
    :func:`code_sha256`, if already computed; an :class:`AgentInfo` carries it) and the
    run's settings."""
    code = code or getattr(agent, "code_sha256", None) or code_sha256(agent)
    return RunIdentity(agent.name, str(agent.version), code, git_commit, protocol_name, env_id,
                       int(n_demos), int(seed), get_protocol(protocol_name).budget(env_id),
                       settings_of(agent, env_id))


def settings_of(agent: Agent | AgentInfo, env_id: str) -> str:
    """The hash of the settings ``agent`` reports for ``env_id`` (``""``: none), as its rows record it."""
    if isinstance(agent, AgentInfo):
        return agent.settings_sha256.get(env_id, "")
    if not reports_settings(agent):
        return ""
    return settings_sha256(getattr(agent, "settings")(env_id))  # noqa: B009 - optional, not in Agent's protocol


def run_one(agent_spec: str, protocol_name: str, env_id: str, n_demos: int, seed: int, *,
            snapshot: Path | None = None, snapshot_every_s: float = SNAPSHOT_EVERY_S,
            on_progress: Callable[[dict], None] | None = None, sandboxed: bool = True) -> dict:
    """Train and evaluate one run, in this process.

    Args:
        agent_spec: as for :func:`~ifo_bench.agent.resolve_agent`.
        protocol_name: a key of :data:`~ifo_bench.protocol.PROTOCOLS`.
        env_id: the task's id; n_demos, seed: the run's demo count and seed.
        snapshot: where the run keeps its snapshot (``None``: it takes none); a valid one
            found there is resumed from (:mod:`ifo_bench.snapshot`).
        snapshot_every_s: the least wall time between two snapshots.
        on_progress: called with each learning-curve point as the agent records it.
        sandboxed: restrict the agent's process (:mod:`ifo_bench.harness.sandbox`) where the
            system can; its row's ``sandbox`` says what held.

    The agent's code (importing and resolving it, ``train`` and every policy call) runs in
    a process of its own (:mod:`ifo_bench.harness.server`), started before this process
    loads any env, demo or expert; this process owns the envs, the budget, the learning
    curve and the evaluation, and runs none of it.

    Returns:
        The results row (:data:`~ifo_bench.results.COLUMNS`); its ``_progress`` holds the
        learning-curve points (not a CSV column). Never raises: a failure is a row with
        ``status="failed"`` and the error.
    """
    protocol = get_protocol(protocol_name)
    row = _base_row(agent_spec, "", protocol_name, env_id, n_demos, seed)
    start = time.perf_counter()
    harness = agent_process = None
    folder = tempfile.mkdtemp(prefix=run_folder_prefix(os.getpid()))  # the agent may write here (the ledger)
    try:
        ledger.start(folder)  # every env step of the run, in any process it starts (the agent's too)
        agent_process = AgentProcess(agent_spec, seed=seed, sandboxed=sandboxed and not reads_experts(agent_spec),
                                     writable=(folder,), scratch=os.path.join(folder, "tmp"))
        info = agent_process.describe()
        row.update(agent=info.name, agent_version=info.version, code_sha256=info.code_sha256,
                   settings_sha256=settings_of(info, env_id), **info.flags())
        logger = logging.getLogger(f"ifo_bench.run.{info.name}.{task_of(env_id)}.{seed}")
        snapshots = None
        if snapshot is not None:
            identity = run_identity(info, protocol_name, env_id, n_demos, seed, row["git_commit"])
            snapshots = RunSnapshots(Path(snapshot), identity, snapshot_every_s)
            for note in snapshots.notes:
                logger.warning("%s", note)
        harness = Harness(env_id, protocol.budget(env_id), env_reward=info.uses_env_reward,
                          expert_actions=info.uses_expert_actions, snapshots=snapshots, on_progress=on_progress,
                          logger=logger)
        steps_before = BulletEnv.steps_in_process
        agent_process.start_training({
            "env_id": env_id, "budget": protocol.budget(env_id), "expert_actions": info.uses_expert_actions,
            "logger": logger.name,
            "demos": [stripped(d, with_actions=False) for d in load_demos(env_id, n_demos=n_demos)]})
        try:
            agent_process.serve_training(harness)
        finally:
            ledger.pause()  # the evaluation below is outside the budget
            in_process = BulletEnv.steps_in_process - steps_before
            row["env_steps"] = harness.used
            row["train_wall_time_s"] = round(harness.train_wall_time_s(), 2)
            row["sandbox"] = agent_process.sandbox
        returns = policy_returns(env_id, agent_process.act, protocol.eval_seeds(seed))  # outside the budget
        # after the evaluation: a policy call that steps an env of its own is counted too
        all_steps = max(ledger.total(folder), in_process)
        ledger.stop()
        unaccounted = all_steps - harness.steps_since_resume  # the ledger counts this segment's steps
        if unaccounted > 0:
            raise BudgetExceeded(
                f"the agent's envs took {all_steps:,} steps, {unaccounted:,} of them outside its budgeted envs "
                "(an env made without context.make_env(), or one stepped in another process, where the budget "
                "cannot follow it); step every env with context.make_env() or context.make_vec_env()"
            )
        row.update(
            status="ok", mean_return=float(np.mean(returns)), std_return=float(np.std(returns)),
            normalized_score=float(normalized_score(env_id, float(np.mean(returns)))),
        )
    except Exception as exc:  # the sweep goes on; the error is kept in the row, the traceback beside it
        if isinstance(exc, AgentFailed):  # raised in the agent's process: its line and traceback
            row.update(status="failed", error=one_line(exc.line))
            if exc.trace:
                row["_traceback"] = exc.trace
        else:
            last = traceback.extract_tb(exc.__traceback__)[-1]
            row.update(status="failed", error=one_line(f"{type(exc).__name__}: {exc} (at {Path(last.filename).name}:"
                                                       f"{last.lineno})"))
            row["_traceback"] = "".join(traceback.format_exception(exc))
        if harness is not None:
            row["env_steps"] = harness.used
    finally:
        ledger.stop()
        if agent_process is not None:
            agent_process.end()
        if harness is not None:
            harness.close_all()
        shutil.rmtree(folder, ignore_errors=True)
    earlier = harness.wall_before if harness is not None else 0.0
    row["wall_time_s"] = round(earlier + time.perf_counter() - start, 2)
    if harness is not None:
        row["resumes"] = harness.resumes
        row["machine"] = machine_label(harness.cpu_kinds())
        if harness.snapshots is not None and harness.snapshots.written:
            snaps = harness.snapshots
            harness.logger.info("%d snapshots in this segment, %.2f s in all, the last %.1f MB", snaps.written,
                                snaps.seconds, snaps.last_bytes / 1e6)
    row["_progress"] = harness.progress() if harness is not None else []
    row[DIGEST_COLUMN] = run_digest(row, curve_bytes(row, row["_progress"]))  # as write_curve will write it
    return row


#: The most characters of an error message that a results row keeps (the full traceback
#: goes to a file beside the results).
MAX_ERROR = 500


RUN_FOLDER_PREFIX = "ifo-bench-ledger-"


def run_folder_prefix(pid: int) -> str:
    """How the temporary folder of a run (its step ledger and the agent's ``TMPDIR``) whose
    process is ``pid`` on this host is named: the prefix, then a random part."""
    return f"{RUN_FOLDER_PREFIX}{pid}-{platform.node()}-"


def remove_run_folders(pid: int | None = None) -> None:
    """Remove the temporary folders of this host's runs whose process is gone: ``pid``'s (a
    run's process that was killed or stopped, and so could not remove its folder itself), or
    with no ``pid`` every one whose process no longer exists (a sweep killed with its runs).
    An agent may have left gigabytes there."""
    for folder in Path(tempfile.gettempdir()).glob(f"{glob.escape(RUN_FOLDER_PREFIX)}*"):
        owner = folder.name.removeprefix(RUN_FOLDER_PREFIX).split("-", 1)[0]
        if not owner.isdigit() or not folder.name.startswith(run_folder_prefix(int(owner))):
            continue  # another host's (a shared temporary folder), or not named so
        if int(owner) == pid if pid is not None else not process_exists(int(owner)):
            shutil.rmtree(folder, ignore_errors=True)


def one_line(text: str, limit: int = MAX_ERROR) -> str:
    """An error message as one bounded, printable line: control characters (terminal
    escapes, line breaks) shown as ``\\xNN`` escapes, cut at ``limit`` characters."""
    printable = "".join(c if c.isprintable() else f"\\x{ord(c):02x}" for c in text)
    return printable if len(printable) <= limit else printable[: limit - 30] + f"... ({len(printable):,} characters)"


def errors_dir(results_path: Path) -> Path:
    """Where a results file keeps its failed runs' tracebacks: ``results/x.csv`` -> ``results/x.errors/``."""
    return Path(results_path).with_name(Path(results_path).stem + ".errors")


def run_key(agent_name: str, agent_version: str, protocol: str, env_id: str, n_demos: int, seed: int) -> tuple:
    """A run's identity in a results file, with the types normalized for comparison."""
    return (agent_name, str(agent_version), protocol, env_id, int(n_demos), int(seed))


def code_change(output: Path, agent: AgentInfo, env_ids: Iterable[str] | None = None,
                computations: Computations | None = None) -> str | None:
    """Why ``output``'s rows of this agent and version on ``env_ids`` (default: every task)
    cannot be resumed or added to by the agent's code and settings as they are now
    (``None``: they can): rows of another computation (:mod:`ifo_bench.identity`) under the
    same version, which a table would average with the new ones. ``computations``: the
    record's equivalences (``ifo-bench replay-check``); rows they link to the identity of
    now are the same computation, and new runs may join them. The claim of a run whose
    process is gone holds no result, so it is no such row (its run starts again)."""
    computations = computations if computations is not None else Computations()
    frame = read_results(output)
    dead_claim = (frame["status"] == "running") & ~live_claims(frame)
    mine = frame[(frame["agent"] == agent.name) & (frame["agent_version"] == str(agent.version)) & ~dead_claim]
    wanted = set(mine["env_id"]) if env_ids is None else set(env_ids)
    for env_id in sorted(wanted):
        now = Identity(str(agent.version), agent.code_sha256, settings_of(agent, env_id))
        for row in mine[mine["env_id"] == env_id].to_dict("records"):
            then = Identity.of(row)
            if not then.unrecorded and not computations.same(agent.name, env_id, then, now):
                what = "code" if then.code != now.code else "settings"
                return (f"{output} holds rows of {agent.name} {agent.version} on {env_id} made with other {what} "
                        f"({then}; now {now}): a change to an agent's code or to a task's settings makes that "
                        "task's rows another computation; write to another --output (and submit those rows with "
                        "--archive-old) or bump the agent's version; or, if the change left the computation as "
                        f"it was, show it with ifo-bench replay-check {agent.name} --tasks {task_of(env_id)} "
                        f"--obs {obs_type_of(env_id)} --against COMMIT (the rows' commit) and commit its link")
    return None


@dataclass(frozen=True)
class RunPlan:
    """What an ``ifo-bench evaluate`` command line has left to do, from one read of its output
    (two reads could disagree: another process sharing the output claims and finishes runs
    in between)."""

    pending: list[tuple[str, int, int]]  #: to run: not finished and not claimed by a live process
    failed: list[tuple[str, int, int]]  #: recorded as failed and not re-run (no ``retry_failed``)


def plan_runs(output: Path, agent: AgentInfo, protocol_name: str, runs: list[tuple[str, int, int]], *,
              retry_failed: bool = False) -> RunPlan:
    """Which of ``runs`` still need running, and which failed runs are left as recorded:
    a ``failed`` run counts as finished unless ``retry_failed``; a run claimed by a live
    process is that process's."""
    frame = read_results(output)

    def keys(mask: pd.Series) -> set[tuple]:
        return {run_key(*(r[k] for k in KEY)) for r in frame[mask].to_dict("records")}

    claimed, finished = live_claims(frame), frame["status"] == "ok"
    failed = keys(frame["status"] == "failed") - keys(finished | claimed)
    taken = keys(finished | claimed) | (set() if retry_failed else failed)

    def key(run: tuple[str, int, int]) -> tuple:
        return run_key(agent.name, agent.version, protocol_name, *run)

    return RunPlan(pending=[r for r in runs if key(r) not in taken],
                   failed=[] if retry_failed else [r for r in runs if key(r) in failed])


def sweep(
    agent_spec: str,
    protocol_name: str,
    runs: list[tuple[str, int, int]],
    output: Path,
    *,
    workers: int = 1,
    backend: str = "local",
    address: str | None = None,
    on_row: Callable[[dict], None] | None = None,
    time_limit_s: float | None = None,
    on_progress: Callable[[tuple, dict], None] | None = None,
    snapshot_every_s: float | None = SNAPSHOT_EVERY_S,
    sandboxed: bool = True,
    agent_info: AgentInfo | None = None,
) -> pd.DataFrame:
    """Run every ``(env_id, n_demos, seed)`` in ``runs`` and write each row to ``output``.

    Args:
        agent_spec: as for :func:`~ifo_bench.agent.resolve_agent`.
        protocol_name: a key of :data:`~ifo_bench.protocol.PROTOCOLS`.
        runs: the runs, e.g. from :meth:`EvaluationProtocol.runs <ifo_bench.protocol.EvaluationProtocol.runs>`.
        output: the results CSV; rows are added to it (atomically, one per finished run).
        workers: local processes running at once.
        backend: ``"local"`` or ``"ray"``.
        address: the Ray cluster (``backend="ray"``; default: start a local one).
        on_row: called with each finished row.
        time_limit_s: a run's wall-clock limit (default: the protocol's).
        on_progress: called with ``((env_id, n_demos, seed), point)`` per curve point.
        snapshot_every_s: the least wall time between two snapshots of a run (``None``: no
            snapshots); a run interrupted after one resumes from it (:mod:`ifo_bench.snapshot`).
        sandboxed: restrict each run's agent process (:mod:`ifo_bench.harness.sandbox`);
            ``False`` (``--no-sandbox``) where that breaks an agent; rows say what held.
        agent_info: what :func:`describe_agent` said of ``agent_spec``, if the caller asked
            already (the agent is resolved in a process of its own, never in this one).

    Returns:
        Every row of ``output`` after the sweep (earlier runs included).

    ``backend="local"``: each run in a process of its own, ``workers`` at a time, stopped
    after ``time_limit_s`` (default: the protocol's :meth:`~ifo_bench.protocol.EvaluationProtocol.time_limit_s`);
    a run that crashes its process (``os._exit``, a segfault, the OOM killer), hangs or
    overruns becomes a ``failed`` row saying so, and the sweep goes on.
    ``backend="ray"`` sends each run to a Ray cluster (``address``, default: a local one),
    where a run that crashes its worker or overruns becomes a ``failed`` row in the same way.
    Results do not depend on the backend: each run is a pure function of its arguments.
    Each run is claimed in ``output`` just before it starts (:func:`claim_run`), so that
    processes sharing ``output`` split the runs between them instead of repeating them.
    Local runs stream their learning-curve points: appended to the run's partial curve
    as they come (a killed run keeps its curve so far) and passed to
    ``on_progress((env_id, n_demos, seed), point)``.
    Runs that take snapshots (agents that call ``context.checkpoint``) keep them in
    ``output``'s ``.snapshots`` folder; a run killed with the sweep resumes from its newest
    valid snapshot when the sweep is run again, and its time limit counts every segment.
    """
    agent = agent_info or describe_agent(agent_spec, sandboxed=sandboxed)
    code, commit = agent.code_sha256, head_commit()  # once per sweep, not per run started
    remove_run_folders()  # those of runs killed with an earlier sweep
    log = logging.getLogger("ifo_bench.evaluate")

    def claimed(queue):
        """The next runs of ``queue`` that this process claims (others are skipped)."""
        for env_id, n_demos, seed in queue:
            base = {**_base_row(agent.name, str(agent.version), protocol_name, env_id, n_demos, seed),
                    **declared_flags(agent), "code_sha256": code, "settings_sha256": settings_of(agent, env_id)}
            if claim_run(output, base):
                # a partial curve left by an earlier, killed attempt is not this attempt's (a resumed
                # run streams its points up to the snapshot again)
                partial_curve_path(output, base).unlink(missing_ok=True)
                snapshot = None if snapshot_every_s is None else snapshot_of(base)
                yield (agent_spec, protocol_name, env_id, n_demos, seed, snapshot, snapshot_every_s or 0.0, sandboxed)
            else:
                log.warning("%s demos=%s seed=%s: finished or claimed by another process; skipped",
                            env_id, n_demos, seed)

    def snapshot_of(row) -> Path:
        return snapshot_path(output, curve_name(row).removesuffix(".csv"))

    def earlier_wall_time(args) -> float:
        """Training wall time of a run's earlier segments, from its snapshot's header."""
        if args[5] is None:
            return 0.0
        identity = run_identity(agent, args[1], args[2], args[3], args[4], commit, code)
        for path in (args[5], args[5].with_name(args[5].name + ".prev")):
            try:
                return float(read_header(path, identity)["counters"]["train_wall_time_s"])
            except (SnapshotError, KeyError, TypeError, ValueError):
                continue
        return 0.0

    def record(row):
        progress = row.pop("_progress", [])
        trace = row.pop("_traceback", None)
        if trace is not None:  # the whole traceback, which the row's one line points to
            path = errors_dir(output) / curve_name(row).replace(".csv", ".log")
            atomic_write_bytes(path, trace.encode("utf-8", "replace"))
            where = f" (traceback: {path.parent.name}/{path.name} beside the results)"
            row["error"] = one_line(row["error"], max(80, MAX_ERROR - len(where))) + where
        curve = None
        try:
            written = write_curve(output, row, progress)  # before the row: a row implies its curve
            if written is not None:
                curve = written.read_bytes()  # as written, not rendered a second time
        except Exception as exc:  # a curve that cannot be written must not cost the run's result
            log.warning("no learning curve for %s seed %s: %s", row["env_id"], row["seed"], exc)
        row[DIGEST_COLUMN] = run_digest(row, curve)  # the row and curve as written: what submit checks
        append_row(output, row)
        if snapshot_every_s is not None:
            remove_snapshots(snapshot_of(row))  # the row is the run's result now
        if on_row is not None:
            on_row(row)

    protocol = get_protocol(protocol_name)

    def failed(args, error: str, started: float) -> dict:
        """The row of a run that its process or Ray worker could not finish: ``error`` says why."""
        row = _base_row(agent.name, str(agent.version), *args[1:5])
        return {**row, **declared_flags(agent), "code_sha256": code, "settings_sha256": settings_of(agent, args[2]),
                "status": "failed", "error": one_line(error),
                "wall_time_s": round(time.monotonic() - started, 2)}

    def limit_of(args) -> float:
        """A run's wall-clock limit for this segment: the run's limit less its earlier segments'."""
        return (time_limit_s or protocol.time_limit_s(args[2])) - earlier_wall_time(args)

    if backend == "ray":
        _sweep_ray(list(claimed(runs)), address, record, failed, limit_of)
    else:
        def on_point(args, point) -> None:
            key = dict(zip(("agent", "agent_version", "protocol", "env_id", "n_demos", "seed"),
                           (agent.name, str(agent.version), *args[1:5]), strict=True))
            append_point(output, key, point)
            if on_progress is not None:
                on_progress(tuple(args[2:5]), point)

        processes.run_isolated(claimed(runs), max(1, workers), _child, limit_of=limit_of, record=record, failed=failed,
                               on_point=on_point, on_exit=remove_run_folders,
                               name=lambda args: f"ifo-bench run {args[2]} seed {args[4]}")
    return read_results(output)


def _child(connection, args) -> None:
    """A local run's process: :func:`run_one` on ``args``, its points and row sent to the sweep."""
    import signal

    processes.die_with_parent()
    processes.adopt_orphans()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the sweep's to handle: one line, no traceback per run
    row = run_one(*args[:5], snapshot=args[5], snapshot_every_s=args[6], sandboxed=args[7],
                  on_progress=lambda point: connection.send(("point", point)))
    connection.send(("result", row))
    connection.close()
    # The run ends here, whatever the agent left behind: processes it started (in a session of
    # their own too) are killed, and the process exits without waiting for the agent's threads.
    processes.end_descendants()
    os._exit(0)


def _run_in_a_worker(*args, **kwargs) -> dict:
    """:func:`run_one` in a process that outlives the run (a Ray worker): as a local run's
    process does, it adopts the run's orphans and ends every process the run started (the
    agent's, and any it started, in sessions of their own too) before it returns."""
    processes.adopt_orphans()
    before = processes.descendants()
    try:
        return run_one(*args, **kwargs)
    finally:
        processes.end_descendants(spare=before)


def _sweep_ray(args, address, record, failed, limit_of) -> None:
    """Each run as a Ray task; a task whose worker dies (SIGKILL, ``os._exit``, the OOM
    killer) or that overruns ``limit_of(args)`` becomes ``failed(args, why, started)``, like
    a local run, and the sweep goes on."""
    try:
        import ray
    except ImportError:
        raise RuntimeError('the ray backend needs the ray extra: pip install "ifo-bench[ray]"') from None
    started_here = not ray.is_initialized()
    if started_here:
        ray.init(address=address, ignore_reinit_error=True, log_to_driver=False)
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(_run_in_a_worker)
        queue, pending = iter(args), {}

        def submit_next() -> None:
            for a in itertools.islice(queue, 1):
                pending[remote.remote(*a[:5], snapshot=a[5], snapshot_every_s=a[6], sandboxed=a[7])] = (
                    a,
                    time.monotonic(),
                    limit_of(a),
                )

        # as many runs at a time as the cluster has CPUs, so that a run's clock starts when it does
        for _ in range(max(1, int(ray.cluster_resources().get("CPU", 1)))):
            submit_next()
        while pending:
            deadline = min(started + limit for _, started, limit in pending.values())
            done, _ = ray.wait(list(pending), num_returns=1, timeout=max(0.0, deadline - time.monotonic()))
            for ref in done:
                a, started, _ = pending.pop(ref)
                try:
                    record(ray.get(ref))
                except ray.exceptions.RayError as exc:  # the run's worker died; the task raised nothing itself
                    record(failed(a, f"the run's Ray worker ended without a result ({type(exc).__name__})", started))
                submit_next()
            for ref, (a, started, limit) in list(pending.items()):
                if time.monotonic() - started >= limit:
                    ray.cancel(ref, force=True)
                    del pending[ref]
                    record(failed(a, processes.timed_out(limit), started))
                    submit_next()
    finally:
        if started_here:
            ray.shutdown()
