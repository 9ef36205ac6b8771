"""One tuning run: an agent on a task with a tuning seed, with config options over the shipped files.

Hyperparameters are chosen on these runs (the ``tune`` protocol's seeds, 100-104, which no
leaderboard protocol uses) and on their learning curves, never on protocol seeds::

    python scripts/tune.py ifo_bench_agents.reinforcement:EnvRewardRL --task Hopper --seed 100 \\
        --label hopper-env-zoo --set rl.normalize_obs=true --set rl.max_kl=0.03

Each label is one setting: its rows go to ``scripts/tuning_runs/<label>.csv`` (curves in
``<label>.curves/``) and its options to ``<label>.json``; a run already in the file is skipped,
and a killed run resumes from its newest snapshot (``<label>.snapshots/``, not committed; the
Figure 4 campaign's save carries them across sessions), so a queue of these commands goes on
where it stopped. ``--set SECTION.KEY=VALUE`` takes a TOML value (``true``, ``0.03``,
``[64, 64]``, ``"ppo"``). ``--obs pixels``: the pixel task (the ``tune-pixels`` protocol; ``--long``: three
times its budget, the ``tune-pixels-long`` protocol, to see where a curve that still climbs goes)::

    python scripts/tune.py ifo_bench_agents.reinforcement:EnvRewardRL --task Walker2D --obs pixels --seed 100 \\
        --label pixels-walker-line-ent0 --set rl.entropy_coef=0.0
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

from ifo_bench.config_options import command_line_options, options_arguments
from ifo_bench.envs.registration import get_env_id
from ifo_bench.evaluate import code_change, sweep
from ifo_bench.harness.server import describe_agent
from ifo_bench.protocol import TUNING_SEEDS, get_protocol
from ifo_bench.record import record_computations
from ifo_bench.results import read_results
from ifo_bench_agents.config import overridden

TUNING_DIR = Path(__file__).parent / "tuning_runs"


def build_parser() -> argparse.ArgumentParser:
    """The command line of one tuning run (also read by scripts/queue_status.py)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("agent", help="a registered agent name or module:Class")
    parser.add_argument("--task", required=True, help="a task, e.g. Hopper")
    parser.add_argument("--obs", choices=("state", "pixels"), default="state",
                        help="its low-dim (default) or pixel variant")
    parser.add_argument("--seed", type=int, required=True, choices=TUNING_SEEDS, help="a tuning seed")
    parser.add_argument("--label", required=True, help="the setting's name: its file in scripts/tuning_runs/")
    parser.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                        help="a config option over the task's shipped file (repeatable)")
    parser.add_argument("--long", action="store_true", help="three times the pixel budget (the tune-pixels-long "
                        "protocol): how far a curve that still climbs at the budget's end goes")
    return parser


def planned_run(args: argparse.Namespace, tuning_dir: Path | None = None) -> tuple[Path, str, tuple[str, int, int]]:
    """Where a tuning run's row goes (in ``tuning_dir``, default :data:`TUNING_DIR`), its
    protocol and its ``(env_id, n_demos, seed)``."""
    if args.long and args.obs != "pixels":
        raise SystemExit("--long is for the pixel tasks (the low-dim walkers have ifo-bench evaluate's long protocol)")
    protocol = "tune" if args.obs == "state" else "tune-pixels-long" if args.long else "tune-pixels"
    # the protocol refuses what it lacks (a seed outside the tuning seeds, an unknown task)
    (run,) = get_protocol(protocol).runs([get_env_id(args.task, args.obs)], seeds=[args.seed])
    return (tuning_dir or TUNING_DIR) / f"{args.label}.csv", protocol, run


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    options = command_line_options(args.set)

    output, protocol, run = planned_run(args)
    task_env = run[0]
    settings = TUNING_DIR / f"{args.label}.json"
    if settings.exists() and json.loads(settings.read_text()) != options:
        raise SystemExit(f"{settings} records other options for label {args.label!r}: {settings.read_text()}")
    TUNING_DIR.mkdir(exist_ok=True)
    settings.write_text(json.dumps(options, indent=1, sort_keys=True) + "\n")

    done = read_results(output)
    if ((done["env_id"] == task_env) & (done["seed"] == args.seed) & (done["status"] == "ok")).any():
        print(f"{args.label}: {args.task} ({args.obs}) seed {args.seed} already in {output}")
        return 0
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s", stream=sys.stdout)
    runs = [run]
    with overridden(options):  # the run's processes are forked within: they see the options
        # a label's rows are one computation, as a protocol file's: rows of other code join them only where a
        # replay-check (with these --set options) linked the two
        refusal = code_change(output, describe_agent(args.agent), [task_env], record_computations())
        if refusal:
            options_note = f" (with this label's options: {options_arguments(args.set)})" if args.set else ""
            raise SystemExit(refusal + options_note)
        rows = sweep(args.agent, protocol, runs, output)
    (row,) = rows[(rows["env_id"] == task_env) & (rows["seed"] == args.seed)].tail(1).to_dict("records")
    print(f"{args.label}: {args.task} ({args.obs}) seed {args.seed}: {row['status']} score "
          f"{row.get('normalized_score')} ({row['wall_time_s']:.0f} s) {row['error']}")
    return 0 if row["status"] == "ok" else 1


if __name__ == "__main__":
    sys.exit(main())
