"""Move the leaderboard rows of retired agent versions into the archive, so that every table
shows one version per agent.

An agent's current version is the one its code declares now (a registered agent, resolved
by name); rows of any other version leave ``leaderboard/leaderboard.csv`` for
``leaderboard/archive/leaderboard.csv`` (appended; duplicates refused), and their learning
curves move to ``leaderboard/archive/curves/``. Agents that do not resolve here (someone
else's) are left alone. Both files are rewritten atomically, the archive first::

    python scripts/retire_versions.py            # then: ifo-bench leaderboard
    python scripts/retire_versions.py --dry-run
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

import pandas as pd

from ifo_bench.agent import registered_agents, resolve_agent
from ifo_bench.curves import curve_name
from ifo_bench.leaderboard import board_curves_dir, find_leaderboard, read_record
from ifo_bench.results import KEY, ResultsError, read_results, write_results


def current_versions(agents) -> dict[str, str]:
    known = registered_agents()
    return {name: str(resolve_agent(name).version) for name in agents if name in known}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--leaderboard", type=Path, default=None, help="the record (default: the checkout's)")
    parser.add_argument("--dry-run", action="store_true", help="say what would move, change nothing")
    args = parser.parse_args()
    board_path = args.leaderboard or find_leaderboard()
    if board_path is None:
        raise SystemExit("no leaderboard found; pass --leaderboard")
    board = read_record(board_path)
    versions = current_versions(board["agent"].unique())
    retired = board.apply(lambda r: r["agent"] in versions and r["agent_version"] != versions[r["agent"]], axis=1)
    moving = board[retired]
    for (agent, version), rows in moving.groupby(["agent", "agent_version"]):
        print(f"{agent} {version}: {len(rows)} rows retire (current version {versions[agent]})")
    if moving.empty or args.dry_run:
        return 0
    archive_path = board_path.parent / "archive" / "leaderboard.csv"
    archive = read_results(archive_path, strict=True)
    merged = pd.concat([archive, moving], ignore_index=True) if not archive.empty else moving
    if merged.duplicated(subset=KEY).any():
        raise ResultsError(f"{archive_path} already holds some of these runs; nothing was moved")
    source, target = board_curves_dir(board_path), board_curves_dir(archive_path)
    target.mkdir(parents=True, exist_ok=True)
    for row in moving.to_dict("records"):
        curve = source / curve_name(row)
        if curve.exists():
            shutil.copy2(curve, target / curve.name)
    write_results(archive_path, merged)  # the archive first: a kill between the two loses no row
    write_results(board_path, board[~retired])
    for row in moving.to_dict("records"):
        (source / curve_name(row)).unlink(missing_ok=True)
    print(f"moved {len(moving)} rows to {archive_path}; {len(board) - len(moving)} stay on {board_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
