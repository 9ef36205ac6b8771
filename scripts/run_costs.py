"""What a protocol's runs cost, measured: each agent's training hours per run on each task (the
median over its finished rows), its env steps per second, and the hours its whole protocol takes
on one worker at those medians (docs/speed.md quotes the pixel protocol's).

    python scripts/run_costs.py                       # the pixels protocol, from the record and diagnostics
    python scripts/run_costs.py --protocol quick results/gaifo-quick.csv

A row's training time is its ``train_wall_time_s`` (every segment of a resumed run), or its
``wall_time_s`` where that was not recorded yet. The rows' machines and loads are whatever they
ran on (the ``machine`` column; the Figure 4 campaign's ran two or three to a 2-core machine), so
these are the costs of the runs as they were made, not of a quiet core.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pandas as pd

from ifo_bench.protocol import get_protocol
from ifo_bench.results import read_results, training_rates

RECORD = [Path(__file__).parents[1] / "leaderboard" / name for name in ("leaderboard.csv", "diagnostics.csv")]


def run_costs(frame: pd.DataFrame, protocol: str) -> pd.DataFrame:
    """Per agent and task of ``protocol``'s finished rows: runs, median training hours a run, env steps/s."""
    done = training_rates(frame[frame["protocol"] == protocol])
    done = done.assign(hours=done["train_s"] / 3600, rate=1 / done["s_per_step"])
    return (done.groupby(["agent", "env_id"])
            .agg(runs=("hours", "size"), hours_per_run=("hours", "median"), env_steps_per_s=("rate", "median"))
            .reset_index())


def protocol_hours(costs: pd.DataFrame, protocol: str) -> pd.DataFrame:
    """Per agent: the hours of one worker its whole protocol takes at the per-task medians, and
    the protocol's tasks it has no finished run on yet (left out of the sum)."""
    spec = get_protocol(protocol)
    runs_per_task = len(spec.demo_counts) * len(spec.seeds)
    rows = []
    for agent, mine in costs.groupby("agent"):
        measured = dict(zip(mine["env_id"], mine["hours_per_run"], strict=True))
        missing = [e for e in spec.env_ids if e not in measured]
        rows.append({"agent": agent, "hours": runs_per_task * sum(measured.get(e, 0.0) for e in spec.env_ids),
                     "runs": runs_per_task * (len(spec.env_ids) - len(missing)),
                     "unmeasured": ", ".join(e.removeprefix("IfO/") for e in missing)})
    return pd.DataFrame(rows, columns=["agent", "hours", "runs", "unmeasured"])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("results", nargs="*", type=Path, default=RECORD,
                        help="results files (default: the leaderboard's record and diagnostics)")
    parser.add_argument("--protocol", default="pixels", help="whose rows and run counts (default: pixels)")
    args = parser.parse_args(argv)
    frame = pd.concat([read_results(path) for path in args.results], ignore_index=True)
    costs = run_costs(frame, args.protocol)
    if costs.empty:
        raise SystemExit(f"no finished {args.protocol} rows in {', '.join(map(str, args.results))}")
    print("| agent | task | runs | hours a run (median) | env steps/s (median) |")
    print("|---|---|---:|---:|---:|")
    for row in costs.itertuples():
        print(f"| {row.agent} | {row.env_id.removeprefix('IfO/')} | {row.runs} | {row.hours_per_run:.2f} | "
              f"{row.env_steps_per_s:,.0f} |")
    print()
    print(f"| agent | its {args.protocol} protocol, hours of one worker | runs counted | tasks with no run yet |")
    print("|---|---:|---:|---|")
    for row in protocol_hours(costs, args.protocol).itertuples():
        print(f"| {row.agent} | {row.hours:.1f} | {row.runs} | {row.unmeasured or '-'} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
