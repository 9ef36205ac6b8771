"""scripts/queue_status.py: where each run of a worker queue stands (from its results file, claim,
partial curve and snapshot) and the hours left at the rates its finished runs were measured at."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from ifo_bench.curves import curve_name, partial_curve_path
from ifo_bench.results import COLUMNS, write_results
from ifo_bench.snapshot import RunIdentity, snapshot_path, write_snapshot

ROOT = Path(__file__).resolve().parents[1]
SWINGUP = "IfO/InvertedPendulumSwingup-v0"
BUDGET = 500_000  # the swing-up's quick budget


@pytest.fixture()
def status(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT / "scripts"))
    import queue_status

    return queue_status


def _row(seed: int, status: str, *, error: str = "", wall: float = 100.0, agent: str = "random") -> dict:
    row = dict.fromkeys(COLUMNS, "")
    row.update(agent=agent, agent_version="1.0", protocol="quick", env_id=SWINGUP, task="InvertedPendulumSwingup",
               obs_type="state", n_demos=10, seed=seed, status=status, error=error, env_steps=BUDGET,
               budget=BUDGET, wall_time_s=wall, train_wall_time_s=wall)
    return row


def _key(seed: int) -> dict:
    return {"agent": "random", "agent_version": "1.0", "protocol": "quick", "env_id": SWINGUP, "n_demos": 10,
            "seed": seed}


def _dead_pid() -> int:
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def test_each_run_of_a_queue_has_its_state_and_the_hours_left_follow_the_measured_rate(tmp_path, status):
    results = tmp_path / "results" / "random.csv"
    results.parent.mkdir()
    live = f"claimed by pid {os.getpid()} on {platform.node()}"
    dead = f"claimed by pid {_dead_pid()} on {platform.node()}"
    write_results(results, pd.DataFrame([_row(0, "ok", wall=100.0), _row(1, "running", error=live),
                                         _row(2, "running", error=dead)]))
    # seed 1 is at 40% by its partial curve; seed 2 was killed at 25% (its snapshot), then its claim's worker died
    partial = partial_curve_path(results, _key(1))
    partial.parent.mkdir(parents=True)
    partial.write_text(json.dumps({"env_steps": 200_000}) + "\n" + '{"env_steps": 3')  # a half-written last line
    identity = RunIdentity("random", "1.0", "code", "commit", "quick", SWINGUP, 10, 2, BUDGET)
    write_snapshot(snapshot_path(results, curve_name(_key(2)).removesuffix(".csv")), identity,
                   {"steps_used": 125_000}, {"harness": {}, "agent": {}})
    queue = tmp_path / "queue.txt"
    command = "ifo-bench evaluate random --tasks InvertedPendulumSwingup --output results/random.csv"
    held = "ifo-bench evaluate random --protocol full --tasks InvertedPendulumSwingup --demos 1 --seeds 0"
    queue.write_text(f"# a comment\n{command} --seeds 0 1 2\n\n# held: {held} --output results/random.csv\n"
                     "echo something else\n")

    stale = partial_curve_path(results, _key(0) | {"seed": 5})  # a killed run's curve, no snapshot: no progress
    stale.write_text(json.dumps({"env_steps": 100_000}) + "\n")
    queue.write_text(queue.read_text() + command.replace("--tasks", "--seeds 5 --tasks").replace(
        "--output results/random.csv", "--output results/random.csv --protocol full --demos 10") + "\n")

    groups, unknown, _ = status.queue_status(queue, tmp_path, rate_files=())

    quick = groups["random quick InvertedPendulumSwingup-v0 (random.csv)"]
    full = groups["random full InvertedPendulumSwingup-v0 (random.csv)"]
    assert full.counts["waiting"] == 1  # seed 5: its stale curve ignored
    assert quick.counts == {"done": 1, "failed": 0, "running": 1, "interrupted": 1, "waiting": 0, "held": 0}
    assert quick.progress == ["s1 40%", "s2 25%"]
    rate = 100.0 / BUDGET  # seed 0's seconds per env step
    assert quick.hours_left == pytest.approx(rate * (300_000 + 375_000) / 3600)
    assert full.counts["held"] == 1 and full.progress == []
    assert full.hours_left == pytest.approx(rate * BUDGET / 3600)  # seed 5 waits for all of its budget
    assert full.hours_held == pytest.approx(rate * BUDGET / 3600)  # the same agent and task: the same rate
    assert len(unknown) == 1 and unknown[0].startswith("line 5: echo something else")


def test_a_failed_row_counts_as_finished_and_a_pair_never_run_is_unmeasured(tmp_path, status):
    results = tmp_path / "r.csv"
    write_results(results, pd.DataFrame([_row(0, "failed")]))
    queue = tmp_path / "queue.txt"
    queue.write_text(f"ifo-bench evaluate random --tasks InvertedPendulumSwingup --seeds 0 1 --output {results}\n")

    (group,) = status.queue_status(queue, tmp_path, rate_files=())[0].values()

    assert group.counts["failed"] == 1 and group.counts["waiting"] == 1
    assert group.unmeasured == 1 and group.hours_left == 0  # no finished run: no rate guessed


def test_rates_come_from_other_files_where_the_queue_has_none(tmp_path, status):
    record = tmp_path / "record.csv"
    write_results(record, pd.DataFrame([_row(5, "ok", wall=50.0), _row(6, "ok", wall=150.0),
                                        _row(7, "ok", wall=100.0, agent="expert")]))
    queue = tmp_path / "queue.txt"
    queue.write_text("ifo-bench evaluate random --tasks InvertedPendulumSwingup --seeds 0 --output results/x.csv\n")

    (group,) = status.queue_status(queue, tmp_path, rate_files=[record])[0].values()

    assert group.unmeasured == 0
    assert group.hours_left == pytest.approx(100.0 / 3600)  # the median of the agent's own two rows


def test_a_tuning_line_is_read_with_tune_py_own_parser(tmp_path, status):
    tuning = tmp_path / "scripts" / "tuning_runs"
    tuning.mkdir(parents=True)
    row = {**_row(100, "ok"), "protocol": "tune"}
    write_results(tuning / "swingup-x.csv", pd.DataFrame([row]))
    queue = tmp_path / "queue.txt"
    queue.write_text("python scripts/tune.py random --task InvertedPendulumSwingup --seed 100 --label swingup-x "
                     "--set rl.max_kl=0.02\n"
                     "python scripts/tune.py random --task InvertedPendulumSwingup --seed 101 --label swingup-x\n"
                     "python scripts/tune.py random --task InvertedPendulumSwingup --seed 7 --label swingup-x\n")

    groups, unknown, _ = status.queue_status(queue, tmp_path, rate_files=())

    group = groups["swingup-x (InvertedPendulumSwingup-v0)"]
    assert group.counts["done"] == 1 and group.counts["waiting"] == 1
    assert len(unknown) == 1 and "line 3" in unknown[0]  # seed 7 is no tuning seed: tune.py would refuse it
    assert "invalid choice: 7" in unknown[0]  # argparse's own reason, not a usage text on stderr


def test_tune_py_refuses_long_on_a_low_dim_task_before_it_writes_anything(status, tmp_path):
    import tune

    args = tune.build_parser().parse_args(["random", "--task", "Hopper", "--seed", "100", "--label", "x", "--long"])
    with pytest.raises(SystemExit, match="--long is for the pixel tasks"):
        tune.planned_run(args, tmp_path)
    args = tune.build_parser().parse_args(["random", "--task", "Hopper", "--obs", "pixels", "--seed", "100",
                                           "--label", "x", "--long"])
    assert tune.planned_run(args, tmp_path) == (tmp_path / "x.csv", "tune-pixels-long",
                                                ("IfO/Hopper-pixels-v0", 10, 100))


def test_an_agent_spec_resolves_to_the_name_its_rows_carry(status):
    assert status.agent_identity("ifo_bench_agents.reinforcement:EnvRewardRL")[0] == "rl-env-reward"
    assert status.agent_identity("random")[0] == "random"


def test_the_command_line_prints_the_table_and_totals(tmp_path):
    queue = tmp_path / "queue.txt"
    queue.write_text("ifo-bench evaluate random --tasks InvertedPendulumSwingup --seeds 0 --output results/x.csv\n")
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "queue_status.py"), str(queue), "--tree",
                          str(tmp_path), "--rates-from"], capture_output=True, text=True, check=True).stdout
    assert "random quick InvertedPendulumSwingup-v0 (x.csv)" in out
    assert "1 run: 0 done, 0 failed, 0 running, 0 interrupted, 1 waiting, 0 held" in out
    assert "1 run with no measured rate yet" in out


def test_run_costs_take_each_tasks_median_and_count_the_protocols_runs(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT / "scripts"))
    import run_costs

    rows = [{**_row(s, "ok", wall=w, agent="gaifo"), "protocol": "pixels", "env_id": "IfO/Hopper-pixels-v0"}
            for s, w in ((0, 3600.0), (1, 7200.0), (2, 10800.0))]
    rows.append({**_row(0, "failed", wall=99999.0, agent="gaifo"), "protocol": "pixels",
                 "env_id": "IfO/Hopper-pixels-v0"})  # a failed run costs no protocol hours
    rows.append({**_row(0, "ok", wall=60.0, agent="gaifo"), "train_wall_time_s": float("nan")})  # quick, not pixels
    frame = pd.DataFrame(rows).astype({"wall_time_s": float, "train_wall_time_s": float, "env_steps": int})

    costs = run_costs.run_costs(frame, "pixels")
    (hopper,) = costs.to_dict("records")
    assert hopper["runs"] == 3 and hopper["hours_per_run"] == pytest.approx(2.0)
    assert hopper["env_steps_per_s"] == pytest.approx(BUDGET / 7200.0)
    (total,) = run_costs.protocol_hours(costs, "pixels").to_dict("records")
    assert total["hours"] == pytest.approx(3 * 2.0) and total["runs"] == 3  # three seeds of the one measured task
    assert "Walker2D-pixels-v0" in total["unmeasured"] and "Hopper" not in total["unmeasured"]


def test_mark_done_marks_the_lines_whose_runs_all_finished_and_only_those(tmp_path, status):
    results = tmp_path / "results" / "random.csv"
    results.parent.mkdir()
    live = f"claimed by pid {os.getpid()} on {platform.node()}"
    other_version = {**_row(4, "ok"), "agent_version": "0.9"}  # evaluate would run seed 4 again at 1.0
    rows = [_row(0, "ok"), _row(1, "ok"), _row(2, "failed"), _row(3, "running", error=live), other_version]
    write_results(results, pd.DataFrame(rows))
    tuning = tmp_path / "scripts" / "tuning_runs"
    tuning.mkdir(parents=True)
    write_results(tuning / "swingup-x.csv", pd.DataFrame([{**_row(100, "ok"), "protocol": "tune"}]))
    command = "ifo-bench evaluate random --tasks InvertedPendulumSwingup --output results/random.csv --seeds"
    tune = "python scripts/tune.py random --task InvertedPendulumSwingup --label swingup-x --seed"
    lines = ["# a comment\n", f"{command} 0 1\n", f"{command} 1 2\n", f"{command} 3\n", f"{command} 4\n",
             f"# held: {command} 0\n", f"  {tune} 100\n", f"{tune} 101\n", "\n", f"{command} 5"]  # the last: no \\n
    queue = tmp_path / "queue.txt"
    queue.write_text("".join(lines))
    before = status.queue_status(queue, tmp_path, rate_files=())

    assert status.mark_done(queue, tmp_path) == [2, 7]

    expected = lines.copy()
    expected[1], expected[6] = f"# done: {command} 0 1\n", f"# done: {tune} 100\n"
    assert queue.read_text() == "".join(expected)  # the rest byte for byte, the last line still without newline
    groups, unknown, wrong_marks = status.queue_status(queue, tmp_path, rate_files=())
    assert (groups, unknown, wrong_marks) == before  # the marked runs still count, as done
    assert status.mark_done(queue, tmp_path) == []  # nothing more to mark, and nothing marked twice
    assert queue.read_text() == "".join(expected)


def test_a_done_mark_on_a_line_with_an_unfinished_run_is_named(tmp_path, status):
    results = tmp_path / "r.csv"
    write_results(results, pd.DataFrame([_row(0, "ok")]))
    queue = tmp_path / "queue.txt"
    command = f"ifo-bench evaluate random --tasks InvertedPendulumSwingup --seeds 0 1 --output {results}"
    queue.write_text(f"# done: {command}\n")

    groups, _, wrong_marks = status.queue_status(queue, tmp_path, rate_files=())

    assert wrong_marks == [f"line 1: {command}"]  # seed 1 has no row: no worker would run it
    (group,) = groups.values()
    assert group.counts["done"] == 1 and group.counts["waiting"] == 1
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "queue_status.py"), str(queue), "--rates-from"],
                         capture_output=True, text=True, check=True).stdout
    assert "marked done, but a run of it has not finished" in out and "line 1:" in out


def test_the_workers_pass_over_a_done_line(tmp_path):
    queue = tmp_path / "queue.txt"
    ran = tmp_path / "ran"
    queue.write_text(f"# done: echo done >> {ran}\necho waiting >> {ran}\n")
    subprocess.run(["bash", str(ROOT / "scripts" / "tuning_worker.sh"), str(queue)], check=True,
                   env={**os.environ, "CLAIMS": str(tmp_path / "claims")}, capture_output=True)
    assert ran.read_text() == "waiting\n"


def test_mark_done_from_the_command_line(tmp_path):
    results = tmp_path / "results" / "x.csv"
    results.parent.mkdir()
    write_results(results, pd.DataFrame([_row(0, "ok")]))
    queue = tmp_path / "queue.txt"
    queue.write_text("ifo-bench evaluate random --tasks InvertedPendulumSwingup --seeds 0 --output results/x.csv\n"
                     "ifo-bench evaluate random --tasks InvertedPendulumSwingup --seeds 1 --output results/x.csv\n")
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "queue_status.py"), str(queue), "--tree",
                          str(tmp_path), "--mark-done"], capture_output=True, text=True, check=True).stdout
    assert f"{queue}: 1 line marked done (lines 1)" in out.replace("\n", "")
    assert queue.read_text().startswith("# done: ifo-bench evaluate random")
