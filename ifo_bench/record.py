"""The leaderboard record: ``leaderboard/leaderboard.csv`` (and ``diagnostics.csv`` beside it),
read strictly, changed only by :func:`submit`, which checks every row and its evidence first.
Its renderings (tables, plots, the web page) are :mod:`ifo_bench.leaderboard`'s."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd

from ifo_bench.curves import curve_name, curves_dir
from ifo_bench.envs.registration import RETIRED_ENV_IDS, get_env_id, obs_type_of, task_of
from ifo_bench.fileio import atomic_write_bytes
from ifo_bench.identity import Computations, check_one_computation, equivalences_path, read_equivalences
from ifo_bench.results import KEY, ResultsError, exclusive, read_results, validate, write_results
from ifo_bench.run_digest import digest_problem

#: Where the record lies in an ifo-bench checkout, relative to its root (:func:`find_leaderboard`);
#: the functions below take the record's path itself, never one relative to the working directory.
RECORD_IN_CHECKOUT = Path("leaderboard") / "leaderboard.csv"
MAX_SUBMISSION_BYTES = 32 * 2**20  # about 80,000 rows: larger files are split, not merged at once


def find_leaderboard(start: Path | None = None) -> Path | None:
    """The record of the ifo-bench checkout we are in: ``leaderboard/leaderboard.csv`` in the
    first folder from ``start`` (default: the current one) upwards that has it beside a
    ``pyproject.toml``; else that of the checkout ifo-bench is installed from (an editable
    install); ``None`` outside any."""
    here = Path.cwd() if start is None else Path(start)
    installed = Path(__file__).resolve().parent.parent
    for folder in [here.resolve(), *here.resolve().parents, installed]:
        candidate = folder / RECORD_IN_CHECKOUT
        if candidate.is_file() and (folder / "pyproject.toml").is_file():
            return candidate
    return None


def record_computations() -> Computations:
    """The identities that the checkout's record links as one computation (its equivalences,
    from ``ifo-bench replay-check``); none outside a checkout."""
    board = find_leaderboard()
    return Computations(read_equivalences(equivalences_path(board)) if board else None)


def read_record(leaderboard: Path) -> pd.DataFrame:
    """The leaderboard record, read strictly: a corrupt record (a truncated line, a
    non-numeric score) is refused with how to restore it, never silently used."""
    try:
        return read_results(leaderboard, strict=True)
    except ResultsError as exc:
        raise ResultsError(
            f"the leaderboard record is corrupt: {exc}. It is kept in git: restore it with "
            f"git checkout -- {leaderboard} (or git log -- {leaderboard} for an older version)"
        ) from None


def board_curves_dir(leaderboard: Path) -> Path:
    """Where the leaderboard keeps its runs' learning curves."""
    return Path(leaderboard).parent / "curves"


def diagnostics_record(leaderboard: Path) -> Path:
    """The record beside the leaderboard that keeps the rows it refuses (diagnostic
    protocols, reference lines): ``ifo-bench submit --diagnostics`` writes it."""
    return Path(leaderboard).parent / "diagnostics.csv"


def archive_rows(leaderboard: Path, board: pd.DataFrame, retire: np.ndarray) -> pd.DataFrame:
    """Move the rows of ``board`` (the record at ``leaderboard``) where ``retire`` is true,
    and their learning curves, into ``archive/`` beside it; returns the rows that stay. The
    archive is written first, so a kill between the two writes loses no row."""
    moving = board[retire]
    if moving.empty:
        return board
    archive_path = Path(leaderboard).parent / "archive" / Path(leaderboard).name
    archive = read_results(archive_path, strict=True)
    merged = pd.concat([archive, moving], ignore_index=True) if not archive.empty else moving
    if merged.duplicated(subset=KEY).any():
        raise ResultsError(f"{archive_path} already holds some of the retired runs; nothing was moved")
    source, target = board_curves_dir(leaderboard), board_curves_dir(archive_path)
    for row in moving.to_dict("records"):
        curve = source / curve_name(row)
        if curve.exists():
            atomic_write_bytes(target / curve.name, curve.read_bytes())
    write_results(archive_path, merged)
    staying = board[~retire]
    write_results(leaderboard, staying)
    for row in moving.to_dict("records"):
        (source / curve_name(row)).unlink(missing_ok=True)
    return staying


def submit(results: Path, leaderboard: Path, *, finished_only: bool = False,
           diagnostics: bool = False, archive_old: bool = False,
           on_archive: Callable[[str], None] | None = None) -> tuple[int, int]:
    """Validate a results file and merge its rows into the leaderboard (or, with
    ``diagnostics``, into the diagnostics record beside it).

    Nothing is written unless every row is valid. A row whose run is already on the
    leaderboard with a different result is refused.

    Args:
        results: a CSV written by ``ifo-bench evaluate``.
        leaderboard: the record to merge into.
        finished_only: leave out the rows of runs still running or failed (a sweep in
            progress) instead of refusing the file for them.
        diagnostics: merge into ``diagnostics.csv`` beside ``leaderboard`` instead: rows
            that the leaderboard refuses (a diagnostic protocol's, such as ``long``, or a
            reference line's that reads the task's reward, such as the env-reward
            diagnostic), checked the same way; their curves go with the leaderboard's, and
            ``ifo-bench leaderboard`` draws the pixel reference lines from them.
        archive_old: rows of another computation of an agent on a task than the record's
            (another version, or a change to its code or to that task's settings: see
            :mod:`ifo_bench.identity`) move the record's rows of that agent on that task,
            and no other, to ``archive/``; without it, such a submission is refused (the
            board holds one computation per agent and task). The diagnostics record keeps
            versions side by side (its table shows each apart): there it moves the rows of
            the same agent, task and version only, and without it nothing is refused for
            being another computation (a re-run of a row's run to another result still is).
        on_archive: called with a line saying what was archived.

    Returns:
        ``(added, already there)``: how many rows were new, and how many were on the
        leaderboard already with the same result.

    Raises:
        ResultsError: a missing, oversized or invalid file, or a conflicting row; the
            message names the row and what is wrong with it.
    """
    results = Path(results)
    if not results.is_file():
        raise ResultsError(
            f"no results file {results}; ifo-bench evaluate AGENT writes one (default results/AGENT-PROTOCOL.csv)"
        )
    size = results.stat().st_size
    if size > MAX_SUBMISSION_BYTES:
        raise ResultsError(f"{results} is {size / 2**20:.0f} MiB, over the {MAX_SUBMISSION_BYTES // 2**20} MiB a "
                           "submission may have; submit it in parts (e.g. one file per agent)")
    new = read_results(results, strict=True)
    if finished_only:
        new = new[new["status"] == "ok"]
    refuse_retired_ids(new, results)
    validate(new, str(results), diagnostics=diagnostics)
    check_evidence(new, results)
    if diagnostics:
        leaderboard = diagnostics_record(leaderboard)
    with exclusive(leaderboard):  # concurrent submits wait for each other; a killed one's temp file is removed
        return _merge(results, new, leaderboard, archive_old, on_archive, one_computation=not diagnostics)


def refuse_retired_ids(frame: pd.DataFrame, results: Path) -> None:
    """Refuse rows of a task id that a new version replaced (:data:`RETIRED_ENV_IDS`): the
    record's rows of it were archived when the version changed, and the board shows the
    current version only."""
    retired = frame[frame["env_id"].isin(RETIRED_ENV_IDS)]
    if not retired.empty:
        i, row = retired.index[0], retired.iloc[0]
        now = get_env_id(task_of(row["env_id"]), obs_type_of(row["env_id"]))
        raise ResultsError(
            f"{results} row {i + 2} ({row['agent']}, seed={row['seed']}) is on {row['env_id']}, a task id that "
            f"{now} replaced ({len(retired)} such rows): the record keeps that version's rows in its archive only. "
            f"Run the agent on {now}, or remove those rows from {results}; nothing was submitted"
        )


def check_evidence(frame: pd.DataFrame, results: Path) -> None:
    """Refuse rows that are not as ``ifo-bench evaluate`` wrote them: each row's
    ``run_digest`` must match the row and its learning curve beside ``results``
    (:mod:`ifo_bench.run_digest`; rows of commits from before digests are exempt)."""
    for i, row in zip(frame.index, frame.to_dict("records"), strict=True):
        problem = digest_problem(row, curves_dir(results) / curve_name(row))
        if problem:
            raise ResultsError(f"{results} row {i + 2} ({row['agent']}, {row['env_id']}, n_demos={row['n_demos']}, "
                               f"seed={row['seed']}): {problem}")


def _same_version(board: pd.DataFrame, new: pd.DataFrame) -> pd.Series:
    """Which rows of ``board`` are of an agent, task and version that ``new`` has rows of."""
    columns = ["agent", "env_id", "agent_version"]
    if board.empty:
        return pd.Series(False, index=board.index, dtype=bool)
    keys = set(map(tuple, new[columns].astype(str).to_numpy()))
    return pd.Series([tuple(row) in keys for row in board[columns].astype(str).to_numpy()], index=board.index,
                     dtype=bool)


def _merge(results: Path, new: pd.DataFrame, leaderboard: Path, archive_old: bool,
           on_archive: Callable[[str], None] | None, one_computation: bool) -> tuple[int, int]:
    """Merge validated rows into the record (under its lock): see :func:`submit`. The
    diagnostics record (``one_computation=False``) keeps its versions side by side: its
    table shows each version apart."""
    board = read_record(leaderboard)
    if (one_computation or archive_old) and not new.empty:
        computations = Computations(read_equivalences(equivalences_path(leaderboard)))
        retire = pd.Series(False, index=board.index)
        # the diagnostics record keeps versions side by side: a re-run there replaces its own version's rows only
        checked = board if one_computation else board[_same_version(board, new)]
        retire[checked.index] = check_one_computation(new, checked, computations, results, archive_old=archive_old)
        if retire.any():
            stale = board[retire].groupby(["agent", "agent_version", "env_id"]).size()
            listing = ", ".join(f"{a} {v} on {e} ({n} rows)" for (a, v, e), n in stale.items())
            board = archive_rows(leaderboard, board, retire.to_numpy())
            if on_archive is not None:
                on_archive(f"moved {listing} to {Path(leaderboard).parent / 'archive'}")
    known = board.set_index(KEY)["mean_return"].to_dict() if not board.empty else {}
    added, same = [], 0
    for i, row in new.iterrows():
        key = tuple(row[k] for k in KEY)
        if key in known:
            if abs(float(known[key]) - float(row["mean_return"])) > 1e-9:
                raise ResultsError(
                    f"{results} row {i + 2}: this run is on the leaderboard with another result (mean return "
                    f"{float(known[key]):.6g} there, {float(row['mean_return']):.6g} here): a run is recorded once; if "
                    "these rows are the task's new computation (a settings or code change re-run), submit them with "
                    "--archive-old, which moves the record's rows of that agent on that task to leaderboard/archive/")
            same += 1
            continue
        added.append(row)
    if added:
        # the curves first: a row on the board implies its curve (where the run recorded one)
        for row in added:
            source = curves_dir(results) / curve_name(row)
            if source.exists():
                atomic_write_bytes(board_curves_dir(leaderboard) / source.name, source.read_bytes())
        frame = pd.concat([board, pd.DataFrame(added)], ignore_index=True) if not board.empty else pd.DataFrame(added)
        write_results(leaderboard, frame)
    return len(added), same
