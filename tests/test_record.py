"""Nothing lost: the record under concurrent submits, killed writers and symlinks, and
evaluate kept out of the leaderboard's folder."""

from __future__ import annotations

import multiprocessing
import os

import pandas as pd
import pytest

from ifo_bench.cli import main
from ifo_bench.leaderboard import submit
from ifo_bench.results import read_results, write_results
from shipped import CHEAP_ENV_ID as TASK

FORK = multiprocessing.get_context("fork")


@pytest.fixture(scope="module")
def random_rows() -> pd.DataFrame:
    """Real rows of the random baseline on the cheapest task, seeds 0-2."""
    from ifo_bench.evaluate import run_one

    return pd.DataFrame([run_one("random", "quick", TASK, 10, seed) for seed in (0, 1, 2)])


def _file_of(rows: pd.DataFrame, path, agent: str):
    write_results(path, rows.assign(agent=agent))
    return path


def _submit_quietly(results, board) -> None:
    submit(results, board)


def test_concurrent_submits_all_land(tmp_path, random_rows):
    """Ten submits at once of three rows each: every row is on the record (without the lock
    the board kept 9 of 30)."""
    board = tmp_path / "board" / "leaderboard.csv"
    board.parent.mkdir()
    files = [_file_of(random_rows, tmp_path / f"r{i}.csv", f"agent-{i}") for i in range(10)]
    processes = [FORK.Process(target=_submit_quietly, args=(f, board)) for f in files]
    for process in processes:
        process.start()
    for process in processes:
        process.join(timeout=120)
        assert process.exitcode == 0
    record = read_results(board, strict=True)
    assert len(record) == 30 and sorted(record["agent"].unique()) == sorted(f"agent-{i}" for i in range(10))


def test_a_killed_writers_temp_file_is_removed_by_the_next_submit(tmp_path, random_rows):
    board = tmp_path / "leaderboard.csv"
    leftover = tmp_path / "leaderboard.csv.k1ll3d.tmp"
    leftover.write_bytes(b"x" * 1000)  # what a writer SIGKILLed mid-write leaves
    submit(_file_of(random_rows, tmp_path / "r.csv", "mine"), board)
    assert not leftover.exists() and len(read_results(board)) == 3


def test_a_symlinked_record_is_followed_not_replaced(tmp_path, random_rows):
    real = tmp_path / "elsewhere" / "leaderboard.csv"
    real.parent.mkdir()
    link = tmp_path / "leaderboard.csv"
    link.symlink_to(real)
    submit(_file_of(random_rows, tmp_path / "r.csv", "mine"), link)
    assert link.is_symlink() and os.readlink(link) == str(real)
    assert len(read_results(real)) == 3


def test_a_symlinked_results_file_is_followed_by_evaluate(tmp_path):
    from ifo_bench.evaluate import sweep

    real = tmp_path / "store" / "r.csv"
    real.parent.mkdir()
    link = tmp_path / "r.csv"
    link.symlink_to(real)
    sweep("random", "quick", [(TASK, 10, 0)], link)
    assert link.is_symlink() and len(read_results(real)) == 1


@pytest.mark.parametrize("output", ["leaderboard/leaderboard.csv", "leaderboard/anything.csv",
                                    "elsewhere/diagnostics.csv"])
def test_evaluate_refuses_to_write_into_the_record(tmp_path, monkeypatch, capsys, output):
    from ifo_bench import leaderboard

    monkeypatch.chdir(tmp_path)
    (tmp_path / "leaderboard").mkdir()
    monkeypatch.setattr(leaderboard, "LEADERBOARD_DIR", tmp_path / "leaderboard")
    assert main(["evaluate", "random", "--tasks", "InvertedDoublePendulum", "--seeds", "0", "--output", output]) == 2
    message = " ".join(capsys.readouterr().out.split())
    assert "rows reach the board only through ifo-bench submit" in message
    assert not (tmp_path / output).exists()


def test_evaluate_refuses_a_folder_as_output(tmp_path, capsys):
    assert main(["evaluate", "random", "--tasks", "InvertedDoublePendulum", "--seeds", "0", "--output", str(tmp_path)]) == 2
    assert "is a folder; give a results CSV" in " ".join(capsys.readouterr().out.split())
