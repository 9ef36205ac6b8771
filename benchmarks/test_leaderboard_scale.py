"""The leaderboard at scale: ``ifo-bench leaderboard`` and ``ifo-bench submit`` on a large board.

    pytest benchmarks/test_leaderboard_scale.py --benchmark-only [--board-agents 120]

The board is today's record plus renamed, score-shifted copies of it (``--board-agents``
records in all; see ``benchmarks/leaderboard_scale.py``, which measures the CLI in fresh
processes with peak memory). The group's baseline is a plain ``pandas.read_csv`` of the board;
the rates are rows per second (of the board read or rendered, of the submission merged).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pandas as pd
import pytest

from ifo_bench.leaderboard import rich_tables, write_outputs
from ifo_bench.record import read_record, submit
from ifo_bench.results import read_results, write_results
from leaderboard_scale import RECORD, copies


@pytest.fixture(scope="module")
def board(tmp_path_factory, request) -> tuple[Path, Path, int]:
    """``(board CSV, a submission CSV of 1,000 further rows, board rows)``."""
    agents = request.config.getoption("--board-agents")
    work = tmp_path_factory.mktemp("board")
    record = read_results(RECORD)
    frame = pd.concat([record, copies(record, 1, agents - 1)], ignore_index=True)
    (work / "leaderboard").mkdir()
    write_results(work / "leaderboard" / "leaderboard.csv", frame)
    submission = copies(record, agents, -(-1000 // len(record))).iloc[:1000]
    write_results(work / "submission.csv", submission)
    return work / "leaderboard" / "leaderboard.csv", work / "submission.csv", len(frame)


def _group(benchmark, rows: int, baseline: bool = False) -> None:
    benchmark.group = f"leaderboard: {rows:,} rows"
    benchmark.extra_info.update(baseline=baseline, units=rows, unit="rows")


def test_read_csv_baseline(benchmark, board) -> None:
    path, _, rows = board
    _group(benchmark, rows, baseline=True)
    assert len(benchmark.pedantic(pd.read_csv, args=(path,), rounds=5)) == rows


def test_leaderboard_tables_and_plots(benchmark, board, tmp_path) -> None:
    path, _, rows = board

    def render() -> None:
        frame = read_record(path)
        rich_tables(frame)
        write_outputs(frame, tmp_path)

    _group(benchmark, rows)
    benchmark.pedantic(render, rounds=3)
    assert (tmp_path / "leaderboard.md").exists()


def test_submit(benchmark, board, tmp_path) -> None:
    path, submission, rows = board
    target = tmp_path / "leaderboard" / "leaderboard.csv"

    def fresh_board():
        target.parent.mkdir(exist_ok=True)
        shutil.copyfile(path, target)
        return (submission, target), {}

    _group(benchmark, rows)
    benchmark.extra_info["units"] = 1000  # rows submitted
    benchmark.pedantic(submit, setup=fresh_board, rounds=3)
    assert len(read_record(target)) == rows + 1000
