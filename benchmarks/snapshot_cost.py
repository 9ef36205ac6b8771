"""What mid-run snapshots cost: seconds per snapshot, its size, and the share of a run's time
at the default interval (one snapshot per 10 minutes) and at every iteration.

    python benchmarks/snapshot_cost.py --task Hopper --steps 20480
    python benchmarks/snapshot_cost.py --task Walker2D --obs pixels --steps 8192

Trains the agent for ``--steps`` env steps with a snapshot at every iteration boundary, in
this process, and prints one line of JSON.
"""

from __future__ import annotations

import argparse
import json
import logging
import tempfile
import time
from pathlib import Path

from ifo_bench.agent import TrainContext, resolve_agent
from ifo_bench.demos import load_demos
from ifo_bench.envs.registration import get_env_id
from ifo_bench.evaluate import SNAPSHOT_EVERY_S, run_identity
from ifo_bench.snapshot import RunSnapshots


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="Hopper")
    parser.add_argument("--obs", default="state", choices=["state", "pixels"])
    parser.add_argument("--agent", default="gaifo")
    parser.add_argument("--steps", type=int, default=20_480)
    args = parser.parse_args()
    env_id = get_env_id(args.task, args.obs)
    agent = resolve_agent(args.agent)
    with tempfile.TemporaryDirectory() as folder:
        identity = run_identity(agent, "quick" if args.obs == "state" else "pixels", env_id, 10, 100, "benchmark")
        snapshots = RunSnapshots(Path(folder) / "run.snapshot", identity, every_s=0.0)
        context = TrainContext(env_id=env_id, demos=load_demos(env_id, n_demos=10),
                               seed=100, budget=args.steps, logger=logging.getLogger("benchmark"), snapshots=snapshots)
        start = time.perf_counter()
        agent.train(context)
        train_s = time.perf_counter() - start
    per_snapshot = snapshots.seconds / max(1, snapshots.written)
    print(json.dumps({
        "task": args.task, "obs": args.obs, "agent": args.agent, "env_steps": context.steps_used,
        "train_s": round(train_s, 2), "snapshots": snapshots.written, "seconds_per_snapshot": round(per_snapshot, 4),
        "snapshot_mb": round(snapshots.last_bytes / 1e6, 2),
        "share_at_every_iteration": round(snapshots.seconds / train_s, 4),
        "share_at_default_interval": round(per_snapshot / SNAPSHOT_EVERY_S, 6),
    }))


if __name__ == "__main__":
    main()
