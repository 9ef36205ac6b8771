"""The protocol, agent plug-ins, ifo-bench evaluate, resume and fault handling."""

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pandas as pd
import pytest

import ifo_bench
from ifo_bench.agent import BudgetExceeded, TrainContext, resolve_agent
from ifo_bench.cli import main
from ifo_bench.envs.registration import task_of
from ifo_bench.evaluate import run_one, sweep
from ifo_bench.protocol import EVAL_SEED_BASE, PROTOCOLS, get_protocol
from ifo_bench.references import EXPERT_EVAL_SEEDS, RANDOM_SEEDS
from ifo_bench.results import COLUMNS, read_results
from shipped import CHEAP_ENV_ID as TASK

REPO = Path(__file__).resolve().parents[1]
EXAMPLE = REPO / "agents" / "example_linear_bco.py"

CHEAP_TASK = task_of(TASK)


def write_agent(tmp_path, body: str, name="faulty") -> Path:
    path = tmp_path / f"{name}.py"
    path.write_text(textwrap.dedent(body))
    return path


# ---------------------------------------------------------------- protocol
def test_protocols_are_fixed():
    quick, full = PROTOCOLS["quick"], PROTOCOLS["full"]
    assert quick.env_ids == tuple(ifo_bench.get_env_id(t) for t in ifo_bench.TASKS)
    assert len(full.seeds) == 10 and len(full.demo_counts) > 1 and len(full.env_ids) == 8
    for protocol in (quick, full):
        for seed in protocol.seeds:
            eval_seeds = set(protocol.eval_seeds(seed))
            assert len(eval_seeds) == protocol.eval_episodes
            assert not eval_seeds & set(range(10_000, 10_050))  # demo seeds
            assert not eval_seeds & (set(RANDOM_SEEDS) | set(EXPERT_EVAL_SEEDS))
    assert not set(full.eval_seeds(0)) & set(full.eval_seeds(1))
    assert min(full.eval_seeds(0)) >= EVAL_SEED_BASE
    with pytest.raises(ValueError, match="quick"):
        get_protocol("nope")


def test_the_long_protocol_triples_the_walkers_budget_and_stays_off_the_leaderboard():
    quick, full, long = PROTOCOLS["quick"], PROTOCOLS["full"], PROTOCOLS["long"]
    assert long.env_ids == (ifo_bench.get_env_id("Hopper"), ifo_bench.get_env_id("Walker2D"))
    assert long.demo_counts == quick.demo_counts and long.seeds == quick.seeds
    for env_id in long.env_ids:
        assert long.budget(env_id) == 3 * quick.budget(env_id) == 3_000_000
        assert long.eval_seeds(0) == quick.eval_seeds(0)
    assert quick.on_leaderboard and full.on_leaderboard and not long.on_leaderboard


def test_the_long_pixel_tuning_protocol_triples_the_pixel_budget_on_the_tuning_seeds_only():
    short, long = PROTOCOLS["tune-pixels"], PROTOCOLS["tune-pixels-long"]
    assert long.env_ids == short.env_ids and long.seeds == short.seeds == (100, 101, 102, 103, 104)
    pixels = ifo_bench.get_env_id("InvertedDoublePendulum", "pixels")
    assert long.budget(pixels) == 3 * short.budget(pixels) == 1_800_000
    assert not long.on_leaderboard


def test_a_selection_outside_the_protocol_is_refused(capsys):
    with pytest.raises(ValueError, match="demo count 3 is not part of the quick protocol; its demo counts are: 10"):
        PROTOCOLS["quick"].runs(demo_counts=[3])
    with pytest.raises(ValueError, match="seed 10 is not part of the full protocol"):
        PROTOCOLS["full"].runs(seeds=[0, 10])
    assert len(PROTOCOLS["full"].runs(demo_counts=[1, 25], seeds=[9])) == 2 * len(PROTOCOLS["full"].env_ids)
    assert main(["evaluate", "random", "--protocol", "long", "--tasks", CHEAP_TASK]) == 2
    assert f"task {TASK} is not part of the long protocol" in capsys.readouterr().out


# ---------------------------------------------------------------- agents
def test_agent_resolution_three_ways():
    assert resolve_agent("random").name == "random"
    assert resolve_agent("ifo_bench.baselines:ExpertAgent").name == "expert"
    assert resolve_agent(str(EXAMPLE)).name == "example-linear-bco"


def test_unknown_agent_lists_available(capsys):
    from ifo_bench.agent import registered_agents

    with pytest.raises(LookupError, match="available: ") as error:
        resolve_agent("nope")
    listed = str(error.value).split("available: ")[1].split(";")[0].split(", ")
    assert listed == sorted(registered_agents()) and {"expert", "random", "gaifo"} <= set(listed)
    assert main(["evaluate", "nope"]) == 2
    assert "available" in capsys.readouterr().out


def test_agents_command_lists_builtins(capsys):
    assert main(["agents"]) == 0
    out = capsys.readouterr().out
    assert "random" in out and "expert" in out


def test_vector_env_steps_count_against_the_budget():
    context = TrainContext(env_id=TASK, demos=[], seed=0,
                           budget=100, logger=None)
    envs = context.make_vec_env(4)
    envs.reset(seed=0)
    for _ in range(5):
        envs.step(envs.action_space.sample())
    assert context.steps_used == 20


def test_budget_is_enforced():
    context = TrainContext(env_id=TASK, demos=[], seed=0,
                           budget=25, logger=None)
    a, b = context.make_env(), context.make_env()
    a.reset(seed=0)
    b.reset(seed=0)
    for i in range(25):
        env = a if i % 2 else b
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
    assert context.steps_used == 25 and context.steps_left == 0
    with pytest.raises(BudgetExceeded, match="budget of 25"):
        a.step(a.action_space.sample())


def test_the_context_gives_the_tasks_spaces_without_taking_a_step():
    context = TrainContext(env_id="IfO/Hopper-v0", demos=[], seed=0, budget=10,
                           logger=__import__("logging").getLogger("t"))
    assert context.observation_space.shape == (15,) and context.action_space.shape == (3,)
    assert context.action_space.dtype == "float32" and context.steps_used == 0


def test_state_only_agents_cannot_read_actions():
    context = TrainContext(env_id=TASK, demos=ifo_bench.load_demos(TASK, n_demos=1), seed=0, budget=1, logger=None)
    assert all(d.actions is None for d in context.demos)
    with pytest.raises(PermissionError, match="uses_expert_actions"):
        context.demos_with_actions()


# ---------------------------------------------------------------- runs and faults
def test_example_agent_runs_and_improves_on_random():
    if TASK != "IfO/InvertedDoublePendulum-v0":
        pytest.skip("needs the double pendulum's frozen expert (issue 3)")
    row = run_one(str(EXAMPLE), "quick", TASK, 10, 0)
    assert row["status"] == "ok", row["error"]
    assert 0 < row["env_steps"] <= row["budget"]
    assert row["normalized_score"] > 0.5, "linear BCO balances the double pendulum (it scores about 1)"


@pytest.mark.parametrize(
    "body, error",
    [
        ("def train(self, context):\n        raise RuntimeError('boom')", "RuntimeError: boom"),
        ("def train(self, context):\n        return lambda obs: np.full(1, np.nan, dtype=np.float32)", "NaN"),
        ("def train(self, context):\n        return lambda obs: np.zeros(5, dtype=np.float32)", "shape"),
        (
            "def train(self, context):\n        env = context.make_env()\n        env.reset(seed=0)\n"
            "        while True:\n            if any(env.step(env.action_space.sample())[2:4]):\n"
            "                env.reset()",
            "BudgetExceeded",
        ),
        (
            "def train(self, context):\n        import gymnasium as gym\n        env = gym.make(context.env_id)\n"
            "        env.reset(seed=0)\n        env.step(env.action_space.sample())\n"
            "        return lambda obs: np.zeros(1, dtype=np.float32)",
            "make them with context.make_env()",
        ),
    ],
)
def test_failures_are_recorded_and_the_sweep_goes_on(tmp_path, body, error, monkeypatch):
    from ifo_bench import protocol

    monkeypatch.setitem(protocol.STEP_BUDGETS, CHEAP_TASK, 2000)  # a budget quickly exhausted
    monkeypatch.setitem(PROTOCOLS, "quick", PROTOCOLS["quick"].__class__(
        "quick", PROTOCOLS["quick"].env_ids, (10,), (0, 1, 2), eval_episodes=2))
    source = "import numpy as np\n\n\nclass Faulty:\n    name = 'faulty'\n    version = '0'\n\n    " + body + "\n"
    path = tmp_path / "faulty.py"
    path.write_text(source)
    out = tmp_path / "results.csv"
    frame = sweep(str(path), "quick", [(TASK, 10, 0), (TASK, 10, 1)], out)
    assert list(frame["status"]) == ["failed", "failed"], "both runs are recorded; the sweep did not stop"
    assert all(error in e for e in frame["error"])


def test_resume_skips_finished_runs(tmp_path):
    out = tmp_path / "r.csv"
    assert main(["evaluate", "random", "--tasks", CHEAP_TASK, "--seeds", "0", "--output", str(out)]) == 0
    first = read_results(out)
    assert len(first) == 1 and list(first.columns) == COLUMNS
    assert main(["evaluate", "random", "--tasks", CHEAP_TASK, "--seeds", "0", "1", "--output", str(out)]) == 0
    second = read_results(out)
    assert len(second) == 2
    pd.testing.assert_series_equal(second.iloc[0], first.iloc[0], check_names=False)


def test_a_killed_writers_temporary_file_is_removed_by_the_next_write(tmp_path):
    from ifo_bench.results import append_row

    out = tmp_path / "r.csv"
    leftover = tmp_path / "r.csv.abc123.tmp"
    leftover.write_text("half a row")
    other = tmp_path / "other.csv.abc123.tmp"
    other.write_text("another file's")
    append_row(out, {"agent": "a", "agent_version": "1", "protocol": "quick", "env_id": TASK, "n_demos": 10,
                     "seed": 0, "status": "ok"})
    assert not leftover.exists() and other.exists()


def test_retry_failed_reruns_the_failed_runs_and_only_those(tmp_path, capsys):
    marker = tmp_path / "fail-seed-1"
    marker.touch()
    agent = write_agent(tmp_path, f"""
        import pathlib
        import numpy as np

        class Flaky:
            name = "flaky"
            version = "0"

            def train(self, context):
                if context.seed == 1 and pathlib.Path({str(marker)!r}).exists():
                    raise RuntimeError("seed 1 fails while the marker exists")
                return lambda obs: np.zeros(1, dtype=np.float32)
        """, name="flaky")
    out = tmp_path / "r.csv"
    command = ["evaluate", str(agent), "--tasks", CHEAP_TASK, "--seeds", "0", "1", "--output", str(out)]
    assert main(command) == 1
    first = read_results(out).set_index("seed")
    assert list(first["status"]) == ["ok", "failed"]
    marker.unlink()  # the agent is fixed
    capsys.readouterr()
    assert main(command) == 1, "without --retry-failed nothing runs, and a failed run remains: exit 1"
    assert "1 of the recorded runs failed; re-run them with --retry-failed" in capsys.readouterr().out
    assert read_results(out).set_index("seed")["status"].to_dict() == {0: "ok", 1: "failed"}
    assert main(command + ["--retry-failed"]) == 0
    retried = read_results(out).set_index("seed")
    assert retried["status"].to_dict() == {0: "ok", 1: "ok"}, "the failed row is replaced, not kept beside"
    assert retried.loc[0, "date"] == first.loc[0, "date"], "the finished run is not re-run"


SLOW_AGENT = """
    import time
    import numpy as np

    class Slow:
        name = "slow"
        version = "1"

        def train(self, context):
            time.sleep({seconds})
            return lambda obs: np.zeros(1, dtype=np.float32)
"""


def test_kill_9_loses_no_row_and_leaves_none_half_written(tmp_path):
    slow = write_agent(tmp_path, SLOW_AGENT.format(seconds=1.5), name="slow")
    out = tmp_path / "r.csv"
    cmd = [sys.executable, "-m", "ifo_bench", "evaluate", str(slow), "--tasks", CHEAP_TASK,
           "--demos", "10", "--output", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 60
    while time.time() < deadline and (not out.exists() or (read_results(out)["status"] == "ok").sum() < 1):
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    survived = read_results(out)
    finished = survived[survived["status"] == "ok"]
    assert 1 <= len(finished) < 3
    # besides them, at most the claim of the run that was going on (its process is gone)
    assert set(survived["status"]) <= {"ok", "running"} and (survived["status"] == "running").sum() <= 1
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    # a kill in the middle of a write can leave that write's temporary file (never read as
    # results); the next run's first write under the lock removes it
    assert not list(tmp_path.glob("*.tmp")), "no temporary file is left behind after the rerun"
    final = read_results(out)
    assert sorted(final["seed"]) == [0, 1, 2] and (final["status"] == "ok").all(), "the stale claim was re-run"
    pd.testing.assert_frame_equal(final.iloc[: len(finished)], finished.reset_index(drop=True))


def test_two_evaluate_processes_sharing_an_output_split_the_runs(tmp_path):
    slow = write_agent(tmp_path, SLOW_AGENT.format(seconds=1.0), name="slow")
    out = tmp_path / "shared.csv"
    cmd = [sys.executable, "-m", "ifo_bench", "evaluate", str(slow), "--protocol", "full", "--tasks", CHEAP_TASK,
           "--demos", "10", "--seeds", "0", "1", "2", "3", "4", "5", "--output", str(out)]
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True) for _ in range(2)]
    printed = [p.communicate(timeout=120)[0] for p in procs]
    assert [p.returncode for p in procs] == [0, 0], "\n\n".join(text[-3000:] for text in printed)
    final = read_results(out)
    assert sorted(final["seed"]) == [0, 1, 2, 3, 4, 5], "every run once: none repeated, none lost"
    assert (final["status"] == "ok").all()


def test_a_run_claimed_by_another_process_while_evaluate_plans_is_no_failure(tmp_path, monkeypatch, capsys):
    """Another process sharing the output claims a run just after this one read which runs are
    pending (as two workers started together do): the run is skipped, and nothing failed."""
    import platform

    import ifo_bench.evaluate as evaluate
    from ifo_bench.results import claim_run

    out = tmp_path / "shared.csv"
    plan = evaluate.plan_runs

    def plan_then_the_other_process_claims(output, agent, protocol_name, runs, **kwargs):
        pending = plan(output, agent, protocol_name, runs, **kwargs)
        if not out.exists():  # the other process: this test's, alive for the whole sweep
            row = {"agent": agent.name, "agent_version": str(agent.version), "protocol": protocol_name,
                   "env_id": runs[0][0], "n_demos": runs[0][1], "seed": runs[0][2]}
            assert claim_run(out, row)
        return pending

    monkeypatch.setattr(evaluate, "plan_runs", plan_then_the_other_process_claims)
    assert main(["evaluate", "random", "--tasks", CHEAP_TASK, "--seeds", "0", "1", "--output", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "failed" not in printed, printed
    final = read_results(out).set_index("seed")
    assert final["status"].to_dict() == {0: "running", 1: "ok"}, "the claimed run is left to its claimer"
    assert final.loc[0, "error"] == f"claimed by pid {os.getpid()} on {platform.node()}"


def test_workers_give_the_same_results(tmp_path):
    runs = [(TASK, 10, s) for s in (0, 1)]
    one = sweep("random", "quick", runs, tmp_path / "a.csv", workers=1)
    two = sweep("random", "quick", runs, tmp_path / "b.csv", workers=2)
    cols = ["env_id", "seed", "mean_return", "normalized_score"]
    pd.testing.assert_frame_equal(one[cols].sort_values("seed").reset_index(drop=True),
                                  two[cols].sort_values("seed").reset_index(drop=True))


def test_ray_backend_gives_identical_results(tmp_path):
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        runs = [(TASK, 10, s) for s in (0, 1)]
        via_ray = sweep("random", "quick", runs, tmp_path / "ray.csv", backend="ray")
    finally:
        ray.shutdown()
    local = sweep("random", "quick", runs, tmp_path / "local.csv")
    cols = ["env_id", "seed", "status", "mean_return", "normalized_score"]
    pd.testing.assert_frame_equal(via_ray[cols].sort_values("seed").reset_index(drop=True),
                                  local[cols].sort_values("seed").reset_index(drop=True))


@pytest.mark.slow
def test_quick_protocol_random_and_expert_end_to_end(tmp_path):
    out = tmp_path / "r.csv"
    assert main(["evaluate", "random", "--output", str(out), "--workers", "2"]) == 0
    assert main(["evaluate", "expert", "--output", str(out), "--workers", "2"]) == 0
    frame = read_results(out)
    scores = frame.groupby("agent")["normalized_score"].mean()
    assert abs(scores["random"]) < 0.1 and abs(scores["expert"] - 1) < 0.1


def test_concurrent_writers_to_one_results_file_lose_no_row(tmp_path):
    """Two processes appending to the same file (two `ifo-bench evaluate` runs sharing
    --output) keep every row: appends hold a lock on <file>.lock."""
    output = tmp_path / "shared.csv"
    script = textwrap.dedent(f"""
        import sys
        from ifo_bench.results import COLUMNS, append_row
        for seed in range(40):
            row = {{c: "" for c in COLUMNS}}
            row.update(agent=sys.argv[1], agent_version="1", protocol="quick", env_id="{TASK}", n_demos=10,
                       seed=seed, status="ok")
            append_row({str(output)!r}, row)
    """)
    writers = [subprocess.Popen([sys.executable, "-c", script, name]) for name in ("a", "b")]
    assert [w.wait(timeout=120) for w in writers] == [0, 0]
    frame = read_results(output)
    assert sorted(frame.groupby("agent").size().to_dict().items()) == [("a", 40), ("b", 40)]
    assert sorted(p.name for p in output.parent.iterdir()) == [output.name], "no lock or temporary file is left"


@pytest.mark.parametrize("spelling, task", [("hopper", "Hopper"), ("IfO/Hopper-v0", "Hopper"), ("WALKER", "Walker2D"),
                                            ("Walker2D-v0", "Walker2D"), ("invertedd", "InvertedDoublePendulum")])
def test_tasks_take_any_spelling_that_names_one_task(spelling, task):
    from ifo_bench.cli import task_name

    assert task_name(spelling) == task


@pytest.mark.parametrize("spelling, message", [("inverted", "could be InvertedPendulumSwingup, InvertedDoublePendulum"),
                                               ("cheetah", "names no task"),
                                               ("IfO/Hopper-pixels-v0", "--tasks Hopper --obs pixels"),
                                               ("IfO/InvertedDoublePendulum-pixels-v1",
                                                "--tasks InvertedDoublePendulum --obs pixels")])
def test_ambiguous_or_unknown_task_spellings_are_refused_with_the_choices(spelling, message):
    import argparse

    from ifo_bench.cli import task_name

    with pytest.raises(argparse.ArgumentTypeError, match=message):
        task_name(spelling)


def test_each_run_is_evaluated_on_its_own_seeds_episodes():
    from ifo_bench.rollout import policy_returns

    protocol = get_protocol("quick")
    rows = [run_one("expert", "quick", TASK, 10, seed) for seed in (0, 1)]
    assert rows[0]["mean_return"] != rows[1]["mean_return"], "two seeds, two sets of evaluation episodes"
    expected = policy_returns(TASK, ifo_bench.load_expert(TASK), protocol.eval_seeds(1))
    assert rows[1]["mean_return"] == pytest.approx(sum(expected) / len(expected))


@pytest.mark.slow
def test_the_ray_backend_isolates_runs_like_the_local_one(tmp_path):
    """A run that SIGKILLs itself (what the OOM killer does), one that calls os._exit, one that
    runs out of memory and one that hangs become failed rows; the sweep goes on, finishes the
    healthy run and leaves no claim (it ended with a WorkerCrashedError traceback and a
    'running' claim); a process the run started in a session of its own ends with the run."""
    ray = pytest.importorskip("ray")
    pid_file = tmp_path / "child.pid"
    agent = write_agent(tmp_path, f"""
        import os, resource, signal, subprocess, sys, time
        import numpy as np

        class Fragile:
            name = "fragile"
            version = "0"

            def train(self, context):
                fragile = context.task == "InvertedDoublePendulum"
                if fragile and context.seed == 0:
                    os.kill(os.getpid(), signal.SIGKILL)
                if fragile and context.seed == 1:
                    os._exit(3)
                if fragile and context.seed == 2:
                    time.sleep(3600)
                if fragile and context.seed == 3:  # more memory than the process may have
                    resource.setrlimit(resource.RLIMIT_AS, (2 ** 32, 2 ** 32))
                    hog = bytearray(2 ** 33)
                if not fragile:
                    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(3600)"],
                                             start_new_session=True)
                    open({str(pid_file)!r}, "w").write(str(child.pid))
                return lambda obs: np.zeros(1, dtype=np.float32)
        """, name="fragile")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        runs = [(TASK, 10, s) for s in (0, 1, 2, 3)] + [("IfO/InvertedPendulumSwingup-v0", 10, 0)]
        frame = sweep(str(agent), "quick", runs, tmp_path / "r.csv", backend="ray", time_limit_s=150)
    finally:
        ray.shutdown()
    status = {(r["env_id"], r["seed"]): (r["status"], r["error"]) for r in frame.to_dict("records")}
    assert status[(TASK, 0)][0] == status[(TASK, 1)][0] == status[(TASK, 3)][0] == "failed"
    assert "the agent's process ended without a word (exit code -9)" in status[(TASK, 0)][1]
    assert "(exit code 3)" in status[(TASK, 1)][1]
    assert "MemoryError" in status[(TASK, 3)][1]
    assert status[(TASK, 2)][0] == "failed" and "timed out after 150 s" in status[(TASK, 2)][1]
    assert status[("IfO/InvertedPendulumSwingup-v0", 0)][0] == "ok"
    assert not (frame["status"] == "running").any()
    pid = int(pid_file.read_text())
    try:
        alive = open(f"/proc/{pid}/stat").read().split()[2] != "Z"
    except (ProcessLookupError, FileNotFoundError):
        alive = False
    assert not alive, "the run's child in a session of its own outlived it"
