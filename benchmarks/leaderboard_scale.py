"""Time and peak memory of ``ifo-bench leaderboard`` and ``ifo-bench submit`` on a large board.

The board is generated from today's record: ``leaderboard/leaderboard.csv`` itself plus
copies of it under other agent names (``<agent>-copyK``), ``--agents`` records in all, each
copy's scores shifted by a seeded offset, so that it has the record's shape (tasks, demo
counts, seeds per group) at scale and its reference agents among many others. Each
measurement runs the CLI in a fresh process (wall time, and peak resident memory from
``getrusage``), ``--repeats`` times; the table gives medians::

    python benchmarks/leaderboard_scale.py                      # 120 agents' worth (~32,000 rows)
    python benchmarks/leaderboard_scale.py --agents 15 --repeats 1

The submit case merges a ``--submit-rows`` results file (rows of further copies) into the board.
Generated boards have no learning curves (the curve files are per run and optional).
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from ifo_bench.results import read_results, return_bounds, write_results
from ifo_bench.scoring import normalized_score

RECORD = Path(__file__).resolve().parent.parent / "leaderboard" / "leaderboard.csv"


def copies(record: pd.DataFrame, first: int, count: int, seed: int = 0) -> pd.DataFrame:
    """``count`` renamed copies of the record, the K-th with its returns shifted by a seeded
    fraction of each task's expert-random range (scores stay consistent with the returns)."""
    rng = np.random.default_rng(seed + first)
    frames = []
    for k in range(first, first + count):
        frame = record.copy()
        frame["agent"] = frame["agent"] + f"-copy{k}"
        shift = rng.normal(0.0, 0.05, len(frame))
        for env_id, rows in frame.groupby("env_id").groups.items():
            span = normalized_score(env_id, 1.0) - normalized_score(env_id, 0.0)  # score per unit return
            low, high = return_bounds(env_id)  # a shifted return stays one the task allows
            shifted = frame.loc[rows, "mean_return"] + shift[frame.index.get_indexer(rows)] / span
            frame.loc[rows, "mean_return"] = shifted.clip(low, high)
            frame.loc[rows, "normalized_score"] = normalized_score(env_id, frame.loc[rows, "mean_return"].to_numpy())
        frames.append(frame)
    return pd.concat(frames, ignore_index=True)


# Runs the command as its only child, so that RUSAGE_CHILDREN's peak is the command's own.
_PEAK = ("import resource, subprocess, sys; subprocess.run(sys.argv[1:], check=True, stdout=subprocess.DEVNULL); "
         "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)")


def measure(command: list[str]) -> tuple[float, float]:
    """``(wall seconds, peak RSS in MB)`` of ``command``, in a fresh process."""
    start = time.perf_counter()
    peak_kb = subprocess.run([sys.executable, "-c", _PEAK, *command], check=True, capture_output=True, text=True).stdout
    return time.perf_counter() - start, int(peak_kb) / 1024


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--agents", type=int, default=120, help="copies of today's record (default 120)")
    parser.add_argument("--submit-rows", type=int, default=10_000, help="rows of the submitted file")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()

    record = read_results(RECORD)
    work = Path(tempfile.mkdtemp(prefix="ifo-board-"))
    board_dir = work / "leaderboard"
    board_dir.mkdir()
    board = pd.concat([record, copies(record, 1, args.agents - 1)], ignore_index=True)
    extra_copies = -(-args.submit_rows // len(record))
    submission = copies(record, args.agents, extra_copies).iloc[: args.submit_rows]
    write_results(work / "submission.csv", submission)
    cli = [sys.executable, "-m", "ifo_bench"]
    results = {"leaderboard": [], "submit": []}
    for _ in range(args.repeats):
        write_results(board_dir / "leaderboard.csv", board)
        results["submit"].append(measure(cli + ["submit", str(work / "submission.csv"),
                                                "--leaderboard", str(board_dir / "leaderboard.csv")]))
        write_results(board_dir / "leaderboard.csv", board)
        results["leaderboard"].append(measure(cli + ["leaderboard", "--file", str(board_dir / "leaderboard.csv")]))
    print(f"board: {len(board):,} rows ({args.agents} copies of the record's {len(record)}); "
          f"submitted file: {len(submission):,} rows; median of {args.repeats}")
    print("| command | wall time (s) | peak memory (MB) |")
    print("|---|---:|---:|")
    for name, runs in results.items():
        print(f"| ifo-bench {name} | {statistics.median(r[0] for r in runs):.1f} | "
              f"{statistics.median(r[1] for r in runs):.0f} |")
    shutil.rmtree(work)
    return 0


if __name__ == "__main__":
    sys.exit(main())
