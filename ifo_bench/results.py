"""Result rows: the CSV schema, atomic writes, loading and validation."""

from __future__ import annotations

import io
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pandas as pd

from ifo_bench.envs.registration import ENV_IDS, obs_type_of, task_of
from ifo_bench.fileio import atomic_write_bytes

COLUMNS = [
    "agent", "agent_version", "protocol", "env_id", "task", "obs_type", "n_demos", "seed",
    "status", "error", "env_steps", "budget", "wall_time_s", "eval_episodes", "mean_return",
    "std_return", "normalized_score", "uses_expert_actions", "ifo_bench_version", "git_commit",
    "date", "machine",
]
KEY = ["agent", "agent_version", "protocol", "env_id", "n_demos", "seed"]
_TEXT = ["agent", "agent_version", "protocol", "env_id", "task", "obs_type", "status", "error",
         "ifo_bench_version", "git_commit", "date", "machine"]


class ResultsError(ValueError):
    """A results file that cannot be accepted; the message names the row and the reason."""


def read_results(path: Path) -> pd.DataFrame:
    """The rows of a results CSV (an empty frame if the file does not exist)."""
    path = Path(path)
    if not path.exists():
        return pd.DataFrame(columns=COLUMNS)
    try:
        frame = pd.read_csv(path, keep_default_na=False, dtype={c: str for c in _TEXT})
    except (pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise ResultsError(f"{path} is not a readable results CSV: {exc}") from None
    missing = [c for c in COLUMNS if c not in frame.columns]
    if missing:
        raise ResultsError(f"{path} lacks the columns {missing}; expected the columns {COLUMNS}")
    frame = frame[COLUMNS]
    for column in ("n_demos", "seed", "env_steps", "budget", "eval_episodes"):
        frame[column] = pd.to_numeric(frame[column], errors="coerce").fillna(0).astype(int)
    for column in ("wall_time_s", "mean_return", "std_return", "normalized_score"):
        frame[column] = pd.to_numeric(frame[column], errors="coerce")
    return frame


def write_results(path: Path, frame: pd.DataFrame) -> None:
    """Replace ``path`` with ``frame`` atomically: readers see the old or the new file, never half."""
    buffer = io.StringIO()
    frame[COLUMNS].to_csv(buffer, index=False)
    atomic_write_bytes(Path(path), buffer.getvalue().encode())


@contextmanager
def _exclusive(path: Path):
    """Hold an exclusive lock on ``<path>.lock`` (POSIX ``flock``; elsewhere no lock), so that
    two processes appending to one results file cannot drop each other's rows."""
    try:
        import fcntl
    except ImportError:  # not POSIX: one writer per file, as documented
        yield
        return
    lock = Path(f"{path}.lock")
    lock.parent.mkdir(parents=True, exist_ok=True)
    with open(lock, "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def append_row(path: Path, row: dict) -> None:
    """Add one row (re-writing the file atomically, so a kill loses nothing written before;
    under a lock, so that concurrent ``ifo-bench evaluate`` runs can share one file). A
    ``failed`` row of the same run (a re-run with ``--retry-failed``) is replaced."""
    with _exclusive(Path(path)):
        frame = read_results(path)
        if not frame.empty:
            same_run = np.ones(len(frame), dtype=bool)
            for column in KEY:
                same_run &= (frame[column].astype(str) == str(row.get(column))).to_numpy()
            frame = frame[~(same_run & (frame["status"] != "ok").to_numpy())]
        new = pd.DataFrame([{c: row.get(c) for c in COLUMNS}])
        frame = new if frame.empty else pd.concat([frame, new], ignore_index=True)
        write_results(path, frame)


def validate(frame: pd.DataFrame, source: str) -> None:
    """Check submitted rows; raise :class:`ResultsError` naming the first bad row and why."""
    from ifo_bench.protocol import PROTOCOLS
    from ifo_bench.references import normalized_score

    for i, row in frame.iterrows():
        where = f"{source} row {i + 2} ({row['agent']}, {row['env_id']}, n_demos={row['n_demos']}, seed={row['seed']})"
        if row["env_id"] not in ENV_IDS:
            raise ResultsError(f"{where}: unknown task {row['env_id']!r}")
        if row["protocol"] not in PROTOCOLS:
            raise ResultsError(f"{where}: unknown protocol {row['protocol']!r}")
        protocol = PROTOCOLS[row["protocol"]]
        if not protocol.on_leaderboard:
            raise ResultsError(
                f"{where}: the {protocol.name} protocol is a diagnostic or tuning protocol, not comparable "
                "with leaderboard rows; keep its results apart (e.g. leaderboard/diagnostics.csv)"
            )
        if (row["env_id"], int(row["n_demos"]), int(row["seed"])) not in protocol.runs():
            raise ResultsError(f"{where}: not a run of the {row['protocol']} protocol")
        if task_of(row["env_id"]) != row["task"] or obs_type_of(row["env_id"]) != row["obs_type"]:
            raise ResultsError(f"{where}: task/obs_type do not match env_id")
        if row["status"] != "ok":
            raise ResultsError(f"{where}: status is {row['status']!r}; only finished runs go on the leaderboard")
        if int(row["env_steps"]) > protocol.budget(row["env_id"]):
            raise ResultsError(f"{where}: {row['env_steps']} env steps exceed the budget {protocol.budget(row['env_id'])}")
        expected = normalized_score(row["env_id"], float(row["mean_return"]))
        if not np.isclose(float(row["normalized_score"]), expected, rtol=0, atol=1e-6):
            raise ResultsError(
                f"{where}: normalized_score {row['normalized_score']} does not match its mean_return "
                f"{row['mean_return']} under the frozen references (expected {expected:.6f})"
            )
    duplicated = frame.duplicated(subset=KEY, keep=False)
    if duplicated.any():
        i = int(np.flatnonzero(duplicated.to_numpy())[0])
        raise ResultsError(f"{source} row {i + 2}: duplicate run (same {', '.join(KEY)})")
