"""Result rows: the CSV schema, atomic writes, loading and validation."""

from __future__ import annotations

import csv
import glob
import io
import os
import platform
import re
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pandas as pd

from ifo_bench.envs.registration import ALL_ENV_IDS, obs_type_of, task_of
from ifo_bench.fileio import atomic_write_bytes

COLUMNS = [
    "agent", "agent_version", "protocol", "env_id", "task", "obs_type", "n_demos", "seed",
    "status", "error", "env_steps", "budget", "wall_time_s", "eval_episodes", "mean_return",
    "std_return", "normalized_score", "uses_expert_actions", "ifo_bench_version", "git_commit",
    "date", "machine", "uses_env_reward", "resumes", "train_wall_time_s", "code_sha256",
    "sandbox", "run_digest", "settings_sha256",
]
#: Columns added after files were first written, with the value older files mean (a run from
#: before snapshots was never resumed; its training time alone was not recorded).
_LATER_COLUMNS = {"uses_env_reward": "False", "resumes": "0", "train_wall_time_s": "", "code_sha256": "",
                  "sandbox": "", "run_digest": "", "settings_sha256": ""}
_BOOLEAN_COLUMNS = ("uses_expert_actions", "uses_env_reward")
KEY = ["agent", "agent_version", "protocol", "env_id", "n_demos", "seed"]
_TEXT = ["agent", "agent_version", "protocol", "env_id", "task", "obs_type", "status", "error",
         "ifo_bench_version", "git_commit", "date", "machine", "code_sha256", "sandbox", "run_digest",
         "settings_sha256"]


class ResultsError(ValueError):
    """A results file that cannot be accepted; the message names the row and the reason."""


_INTEGERS = ("n_demos", "seed", "env_steps", "budget", "eval_episodes", "resumes")
_FLOATS = ("wall_time_s", "mean_return", "std_return", "normalized_score")
_OPTIONAL_FLOATS = ("train_wall_time_s",)  # empty in rows from before it was recorded
_INTEGER_TEXT = re.compile(r"-?[0-9]+")
_BOOLEANS = {"True": True, "False": False}


def read_results(path: Path, *, strict: bool = False) -> pd.DataFrame:
    """The rows of a results CSV (an empty frame if the file does not exist).

    Every column is read as text and then converted explicitly. ``strict=True`` (the
    leaderboard record and submitted files) refuses, naming the row and column, what a
    lenient read would coerce: a non-integer where an integer belongs, a missing or
    non-finite number in a finished run, a ``uses_expert_actions`` or ``uses_env_reward``
    other than True/False. A file from before ``uses_env_reward`` existed reads as False there.
    """
    path = Path(path)
    if not path.exists():
        return pd.DataFrame(columns=COLUMNS)
    if path.is_dir():
        raise ResultsError(f"{path} is a folder, not a results CSV; pass the file, e.g. results/gaifo-quick.csv")
    try:
        frame = pd.read_csv(path, keep_default_na=False, dtype=str)
    except pd.errors.EmptyDataError:
        raise ResultsError(
            f"{path} is empty: a results CSV starts with its header line ({','.join(COLUMNS)})"
        ) from None
    except (pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise ResultsError(f"{path} is not a readable results CSV: {exc}") from None
    n_fields = len(frame.columns)
    for column, default in _LATER_COLUMNS.items():
        if column not in frame.columns:
            frame[column] = default
    frame["resumes"] = frame["resumes"].replace("", "0")  # a row made by hand without it was not resumed
    missing = [c for c in COLUMNS if c not in frame.columns]
    if missing:
        raise ResultsError(f"{path} lacks the columns {missing}; expected the columns {COLUMNS}")
    if strict:
        _check_lines(path, n_fields)
    frame = frame[COLUMNS].fillna("")  # fields missing from a short line (strict reads refuse those)
    if strict:
        _check_cells(frame, path)
    for column in _INTEGERS:
        frame[column] = pd.to_numeric(frame[column], errors="coerce").fillna(0).astype(int)
    for column in _FLOATS + _OPTIONAL_FLOATS:
        frame[column] = pd.to_numeric(frame[column], errors="coerce")
    for column in _BOOLEAN_COLUMNS:
        frame[column] = frame[column] == "True"  # (strict reads refuse other values)
    return frame


def training_seconds(frame: pd.DataFrame) -> pd.Series:
    """Each row's training wall time: ``train_wall_time_s`` where recorded (every segment of a
    resumed run), else ``wall_time_s`` (rows from before it was recorded: training and evaluation)."""
    return frame["train_wall_time_s"].fillna(frame["wall_time_s"])


def training_rates(frame: pd.DataFrame) -> pd.DataFrame:
    """The finished rows (status ok, with env steps and a training time) with ``train_s``, their
    training seconds, and ``s_per_step``, those seconds per env step: what a run costs."""
    done = frame[(frame["status"] == "ok") & (frame["env_steps"] > 0)]
    done = done.assign(train_s=training_seconds(done))
    return done.assign(s_per_step=done["train_s"] / done["env_steps"]).dropna(subset=["s_per_step"])


def _check_lines(path: Path, n_fields: int) -> None:
    """Every line has the header's number of fields and the file ends with a line break (a
    write cut short leaves neither); our writers always produce both."""
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        raise ResultsError(f"{path} ends in the middle of a line (a truncated write?)")
    for i, fields in enumerate(csv.reader(io.StringIO(data.decode("utf-8")))):
        if fields and len(fields) != n_fields:
            raise ResultsError(f"{path} row {i + 1} has {len(fields)} fields, the header {n_fields}")


def _check_cells(frame: pd.DataFrame, path: Path) -> None:
    finished = (frame["status"] == "ok").to_numpy()
    for column, kind in [(c, "an integer") for c in _INTEGERS] + [(c, "a finite number") for c in _FLOATS]:
        text = frame[column]
        if kind == "an integer":
            bad = ~text.str.fullmatch(_INTEGER_TEXT.pattern).to_numpy()
        else:
            bad = ~np.isfinite(pd.to_numeric(text, errors="coerce").to_numpy(dtype=float)) & finished
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ResultsError(f"{path} row {i + 2}, column {column}: {text.iloc[i]!r} is not {kind}")
    claims = (frame["status"] == "running").to_numpy()  # older claims left these empty
    for column in _BOOLEAN_COLUMNS:
        bad = ~frame[column].isin(list(_BOOLEANS)).to_numpy() & ~claims
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ResultsError(f"{path} row {i + 2}, column {column}: {frame[column].iloc[i]!r} is not True or False")


def write_results(path: Path, frame: pd.DataFrame) -> None:
    """Replace ``path`` with ``frame`` atomically: readers see the old or the new file, never half."""
    buffer = io.StringIO()
    frame[COLUMNS].to_csv(buffer, index=False)
    atomic_write_bytes(Path(path), buffer.getvalue().encode())


@contextmanager
def exclusive(path: Path) -> Iterator[None]:
    """Hold an exclusive lock on the file's folder (POSIX ``flock``; elsewhere no lock) while
    it is read, changed and written, so that two processes writing one results file or the
    leaderboard record cannot drop each other's rows: the second waits. The folder, not the
    file: the file is replaced on every write, and a lock file would be left beside it. A
    symlinked file is locked (and written) where it points."""
    path = Path(os.path.realpath(path))
    try:
        import fcntl
    except ImportError:  # not POSIX: one writer per file, as documented
        yield
        return
    folder = path.parent
    folder.mkdir(parents=True, exist_ok=True)
    handle = os.open(folder, os.O_RDONLY)
    try:
        fcntl.flock(handle, fcntl.LOCK_EX)
        # every writer of this file holds the lock while it writes, so a temporary file of it
        # seen now is a killed writer's leftover (kill -9 mid-write): never read, removed here
        for leftover in folder.glob(f"{glob.escape(path.name)}.*.tmp"):
            leftover.unlink(missing_ok=True)
        yield
    finally:
        os.close(handle)  # closing releases the lock


def _same_run(frame: pd.DataFrame, row: dict) -> np.ndarray:
    same = np.ones(len(frame), dtype=bool)
    for column in KEY:
        same &= (frame[column].astype(str) == str(row.get(column))).to_numpy()
    return same


CLAIM = re.compile(r"claimed by pid (\d+) on (.+)")


def claim_is_live(error: str) -> bool:
    """Whether a ``running`` row's claim (``claimed by pid N on HOST``) may still be
    running: its process exists on this host, or it is another host's (which we cannot see)."""
    match = CLAIM.fullmatch(error)
    if match is None:
        return False
    pid, host = int(match.group(1)), match.group(2)
    return host != platform.node() or process_exists(pid)


def process_exists(pid: int) -> bool:
    """Whether a process ``pid`` exists on this host (another user's too)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, another user's
        return True
    return True


def live_claims(frame: pd.DataFrame) -> pd.Series:
    """Which of ``frame``'s rows are ``running`` claims that may still be running
    (:func:`claim_is_live`); a ``running`` row outside this mask is a dead process's claim."""
    running = frame["status"] == "running"
    return running & frame["error"].fillna("").astype(str).map(claim_is_live).astype(bool)


def claim_run(path: Path, row: dict) -> bool:
    """Claim a run before starting it, so that two ``ifo-bench evaluate`` processes sharing
    one results file never run it twice: under the file's lock, write a ``running`` row
    (``error``: ``claimed by pid N on HOST``) unless the run has finished or a live claim.
    Returns whether this process got it; the finished row replaces the claim."""
    path = Path(path)
    with exclusive(path):
        frame = read_results(path)
        same = _same_run(frame, row) if not frame.empty else np.zeros(0, dtype=bool)
        existing = frame[same]
        if (existing["status"] == "ok").any():
            return False
        if live_claims(existing).any():
            return False
        claim = {**row, "status": "running", "error": f"claimed by pid {os.getpid()} on {platform.node()}"}
        new = pd.DataFrame([{c: claim.get(c) for c in COLUMNS}])
        kept = frame[~same]
        write_results(path, new if kept.empty else pd.concat([kept, new], ignore_index=True))
        return True


def append_row(path: Path, row: dict) -> None:
    """Add one row (re-writing the file atomically, so a kill loses nothing written before;
    under a lock, so that concurrent ``ifo-bench evaluate`` runs can share one file). A
    ``failed`` row of the same run (a re-run with ``--retry-failed``) or its ``running``
    claim is replaced."""
    with exclusive(Path(path)):
        frame = read_results(path)
        if not frame.empty:
            frame = frame[~(_same_run(frame, row) & (frame["status"] != "ok").to_numpy())]
        new = pd.DataFrame([{c: row.get(c) for c in COLUMNS}])
        frame = new if frame.empty else pd.concat([frame, new], ignore_index=True)
        write_results(path, frame)


#: Free-text cells of a row: a value may not start a spreadsheet formula, hold control
#: characters (terminal escapes) or markup, or run past this many characters.
FREE_TEXT = ("ifo_bench_version", "git_commit", "date", "machine", "error", "code_sha256", "sandbox", "run_digest",
             "settings_sha256")
MAX_TEXT = 2000
_FORMULA_START = ("=", "+", "-", "@", "\t", "\r")
_CONTROL_OR_MARKUP = re.compile(r"[\x00-\x1f\x7f<>]")


def text_problem(value: str) -> str | None:
    """Why a free-text cell is refused (``None``: it is fine)."""
    if len(value) > MAX_TEXT:
        return f"is {len(value):,} characters long, over {MAX_TEXT:,}"
    if value.startswith(_FORMULA_START):
        return f"starts with {value[0]!r}, which a spreadsheet reads as a formula"
    found = _CONTROL_OR_MARKUP.search(value)
    if found:
        return f"holds {found.group()!r} (control characters and markup are not allowed)"
    return None


def return_bounds(env_id: str) -> tuple[float, float]:
    """The least and most an episode of the task can return (its env class's ``return_bounds``)."""
    import importlib

    from ifo_bench.envs.registration import TASKS

    module, _, name = TASKS[task_of(env_id)].partition(":")
    return getattr(importlib.import_module(module), name).return_bounds


def validate(frame: pd.DataFrame, source: str, *, diagnostics: bool = False) -> None:
    """Check submitted rows (read with ``strict=True``); raise :class:`ResultsError` naming
    the first bad row and why. ``diagnostics=True`` checks rows for the diagnostics record
    instead: the same checks, but each row must be one that the leaderboard refuses (a
    diagnostic protocol's, or a reference line's that learns from the task's reward)."""
    from ifo_bench.agent import check_agent_name
    from ifo_bench.protocol import PROTOCOLS
    from ifo_bench.scoring import normalized_score

    runs = {name: set(protocol.runs()) for name, protocol in PROTOCOLS.items()}
    for i, row in zip(frame.index, frame.to_dict("records"), strict=True):  # i: the row's place in its file
        where = f"{source} row {i + 2} ({row['agent']}, {row['env_id']}, n_demos={row['n_demos']}, seed={row['seed']})"
        try:
            check_agent_name(row["agent"], row["agent_version"])
        except ValueError as exc:
            raise ResultsError(f"{source} row {i + 2}: {exc}") from None
        if row["env_id"] not in ALL_ENV_IDS:
            raise ResultsError(f"{where}: unknown task {row['env_id']!r}")
        if str(row["git_commit"]).endswith("-dirty"):
            raise ResultsError(
                f"{where}: it was made from a checkout with uncommitted changes to ifo_bench/ or "
                f"agents/ ({row['git_commit']}), so no commit reproduces it; commit them and run it again"
            )
        for column in FREE_TEXT:
            problem = text_problem(str(row[column]))
            if problem:
                raise ResultsError(f"{where}, column {column}: {str(row[column])[:40]!r}... {problem}")
        if row["protocol"] not in PROTOCOLS:
            raise ResultsError(f"{where}: unknown protocol {row['protocol']!r}")
        protocol = PROTOCOLS[row["protocol"]]
        if diagnostics:
            if protocol.on_leaderboard and not row["uses_env_reward"]:
                raise ResultsError(f"{where}: an imitation agent's run of the {protocol.name} protocol belongs on the "
                                   "leaderboard, not among the diagnostics; submit it without --diagnostics")
        elif not protocol.on_leaderboard:
            raise ResultsError(
                f"{where}: the {protocol.name} protocol is a diagnostic or tuning protocol, not comparable "
                "with leaderboard rows; keep its results apart: "
                "ifo-bench submit FILE --diagnostics (leaderboard/diagnostics.csv)"
            )
        if (row["env_id"], int(row["n_demos"]), int(row["seed"])) not in runs[protocol.name]:
            raise ResultsError(f"{where}: not a run of the {row['protocol']} protocol")
        if (row["budget"], row["eval_episodes"]) != (protocol.budget(row["env_id"]), protocol.eval_episodes):
            raise ResultsError(
                f"{where}: budget {row['budget']} and eval_episodes {row['eval_episodes']} are not the protocol's "
                f"({protocol.budget(row['env_id'])} and {protocol.eval_episodes})"
            )
        if task_of(row["env_id"]) != row["task"] or obs_type_of(row["env_id"]) != row["obs_type"]:
            raise ResultsError(f"{where}: task/obs_type do not match env_id")
        if row["uses_env_reward"] and not diagnostics:
            raise ResultsError(
                f"{where}: the agent learns from the task's own reward (uses_env_reward), so it is a reference "
                "line, not an imitation agent; keep its rows apart: "
                "ifo-bench submit FILE --diagnostics (leaderboard/diagnostics.csv)"
            )
        if row["status"] != "ok":
            raise ResultsError(f"{where}: status is {row['status']!r}; only finished runs go on the leaderboard")
        if int(row["env_steps"]) > protocol.budget(row["env_id"]):
            raise ResultsError(
                f"{where}: {row['env_steps']} env steps exceed the budget {protocol.budget(row['env_id'])}"
            )
        for column in ("env_steps", "wall_time_s", "std_return"):
            if row[column] < 0:
                raise ResultsError(f"{where}: {column} {row[column]} is negative")
        expected = normalized_score(row["env_id"], float(row["mean_return"]))
        if not np.isclose(float(row["normalized_score"]), expected, rtol=0, atol=1e-6):
            raise ResultsError(
                f"{where}: normalized_score {row['normalized_score']} does not match its mean_return "
                f"{row['mean_return']} under the frozen references (expected {expected:.6f})"
            )
        low, high = return_bounds(row["env_id"])
        if not low <= float(row["mean_return"]) <= high:
            raise ResultsError(f"{where}: mean_return {row['mean_return']} is outside what the task allows "
                               f"[{low:,.0f}, {high:,.0f}] (per-step reward bounds times the episode length)")
    duplicated = frame.duplicated(subset=KEY, keep=False)
    if duplicated.any():
        i = int(frame.index[np.flatnonzero(duplicated.to_numpy())[0]])
        raise ResultsError(f"{source} row {i + 2}: duplicate run (same {', '.join(KEY)})")
