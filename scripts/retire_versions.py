"""Move the leaderboard rows of retired agent versions into the archive, so that every table
shows one version per agent.

An agent's current version is the one its code declares now (a registered agent, resolved
by name); rows of any other version (but those of a task whose computation the current
version's code is shown to leave as it was: a link to the current version in
``leaderboard/equivalences.csv``, ``ifo-bench replay-check``) leave ``leaderboard/leaderboard.csv`` for
``leaderboard/archive/leaderboard.csv`` (appended; duplicates refused), and their learning
curves move to ``leaderboard/archive/curves/``. Agents that do not resolve here (someone
else's) are left alone. Both files are rewritten atomically, the archive first::

    python scripts/retire_versions.py            # then: ifo-bench leaderboard
    python scripts/retire_versions.py --dry-run
    python scripts/retire_versions.py --dirty    # rows made from a dirty tree, before their clean re-runs are submitted
    python scripts/retire_versions.py --retired-ids [--leaderboard leaderboard/diagnostics.csv]
                                                 # rows of a task id whose new version replaced it (RETIRED_ENV_IDS)
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ifo_bench.agent import registered_agents, resolve_agent
from ifo_bench.envs.registration import RETIRED_ENV_IDS
from ifo_bench.identity import Computations, Identity, equivalences_path, read_equivalences
from ifo_bench.record import archive_rows, find_leaderboard, read_record


def current_versions(agents) -> dict[str, str]:
    known = registered_agents()
    return {name: str(resolve_agent(name).version) for name in agents if name in known}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--leaderboard", type=Path, default=None, help="the record (default: the checkout's)")
    parser.add_argument("--dry-run", action="store_true", help="say what would move, change nothing")
    parser.add_argument("--dirty", action="store_true",
                        help="retire the rows made from a tree with uncommitted changes (git_commit ends in -dirty) "
                             "instead, to be replaced by clean re-runs")
    parser.add_argument("--retired-ids", action="store_true",
                        help="retire the rows of task ids that a new version replaced (e.g. a pixel variant whose view "
                             f"changed: {', '.join(RETIRED_ENV_IDS)}) instead")
    args = parser.parse_args()
    board_path = args.leaderboard or find_leaderboard()
    if board_path is None:
        raise SystemExit("no leaderboard found; pass --leaderboard")
    board = read_record(board_path)
    if args.dirty:
        retired = board["git_commit"].astype(str).str.endswith("-dirty")
        why = {key: "made from a dirty tree" for key in board[retired].groupby(["agent", "agent_version"]).groups}
    elif args.retired_ids:
        retired = board["env_id"].isin(RETIRED_ENV_IDS)
        why = {key: "a task id that a new version replaced" for key in
               board[retired].groupby(["agent", "agent_version"]).groups}
    else:
        versions = current_versions(board["agent"].unique())
        links = read_equivalences(equivalences_path(board_path))
        computations = Computations(links)

        def kept_by_a_link(row) -> bool:
            """Its task's computation is linked to the current version's (the row stands for it)."""
            return any(computations.linked(row["agent"], row["env_id"], Identity.of(row), Identity(
                e["to_version"], e["to_code_sha256"], e["to_settings_sha256"])) for e in links.to_dict("records")
                if e["agent"] == row["agent"] and e["env_id"] == row["env_id"]
                and e["to_version"] == versions[row["agent"]])

        retired = board.apply(lambda r: r["agent"] in versions and r["agent_version"] != versions[r["agent"]]
                              and not kept_by_a_link(r), axis=1)
        why = {(agent, version): f"current version {versions[agent]}" for agent, version in
               board[retired].groupby(["agent", "agent_version"]).groups}
    moving = board[retired]
    for (agent, version), rows in moving.groupby(["agent", "agent_version"]):
        ids = ", ".join(sorted(rows["env_id"].unique()))
        print(f"{agent} {version}: {len(rows)} rows retire ({why[(agent, version)]}; {ids})")
    if moving.empty or args.dry_run:
        return 0
    archive_rows(board_path, board, retired.to_numpy())
    archive_path = board_path.parent / "archive" / board_path.name
    print(f"moved {len(moving)} rows to {archive_path}; {len(board) - len(moving)} stay on {board_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
