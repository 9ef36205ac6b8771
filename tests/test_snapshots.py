"""Mid-run snapshots: exact env states, refused bad files, and runs killed with SIGKILL at
random points that resume to the same score, bit for bit, as the same run uninterrupted."""

from __future__ import annotations

import json
import multiprocessing
import os
import random
import signal
import time
import tracemalloc
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import ifo_bench
from ifo_bench import protocol as protocol_module
from ifo_bench.envs.registration import task_of
from ifo_bench.evaluate import sweep
from ifo_bench.harness.server import agent_state_bytes, agent_state_of
from ifo_bench.results import read_results
from ifo_bench.snapshot import (
    MAGIC,
    RunIdentity,
    SnapshotError,
    load_wrapped_env_state,
    newest_snapshot,
    previous_path,
    read_snapshot,
    snapshot_header,
    snapshot_steps,
    wrapped_env_state,
    write_snapshot,
)
from ifo_bench_agents import config as config_module

gym.register_envs(ifo_bench)
FORK = multiprocessing.get_context("fork")


# ---------------------------------------------------------------- env states
def _steps(env, rng, n: int) -> list:
    out = []
    for _ in range(n):
        obs, reward, terminated, truncated, _ = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
        out.append((obs.copy(), reward, terminated, truncated))
        if terminated or truncated:
            out.append((env.reset()[0].copy(), 0.0, False, False))
    return out


@pytest.mark.parametrize("env_id, before", [("IfO/Hopper-v0", 1300), ("IfO/Walker2D-v0", 300),
                                            ("IfO/InvertedDoublePendulum-v0", 1200),
                                            ("IfO/InvertedPendulumSwingup-v0", 1100),
                                            ("IfO/Hopper-pixels-v0", 150)])
def test_an_env_state_resumes_bit_for_bit_in_a_fresh_env(env_id, before, make_env):
    """Mid-episode, across the resets that follow, in an env whose own first reset had another seed."""
    original, rng = make_env(env_id), np.random.default_rng(0)
    original.reset(seed=5)
    _steps(original, rng, before)
    state, rng_state = wrapped_env_state(original), rng.bit_generator.state
    expected = _steps(original, rng, 1200)
    fresh = make_env(env_id)
    fresh.reset(seed=77)
    load_wrapped_env_state(fresh, state)
    rng.bit_generator.state = rng_state
    resumed = _steps(fresh, rng, 1200)
    assert len(resumed) == len(expected) > 1200  # an episode ended and was reset in between
    for a, b in zip(expected, resumed, strict=True):
        assert np.array_equal(a[0], b[0]) and a[1:] == b[1:]


def test_get_sim_state_alone_is_not_a_full_snapshot_but_get_state_is(make_env):
    """The reason for get_state: on Hopper set_sim_state misses the progress potential and contacts."""
    env = make_env("IfO/Hopper-v0")
    env.reset(seed=1)
    _steps(env, np.random.default_rng(1), 30)
    action = np.full(3, 0.3, np.float32)
    sim, full = env.unwrapped.get_sim_state(), wrapped_env_state(env)
    reference = env.step(action)
    partial, exact = make_env("IfO/Hopper-v0"), make_env("IfO/Hopper-v0")
    partial.reset(seed=1), exact.reset(seed=1)
    partial.unwrapped.set_sim_state(sim)
    load_wrapped_env_state(exact, full)
    assert partial.step(action)[1] != reference[1]
    again = exact.step(action)
    assert np.array_equal(again[0], reference[0]) and again[1] == reference[1]


def test_a_state_of_another_env_is_refused(make_env):
    hopper, walker = make_env("IfO/Hopper-v0"), make_env("IfO/Walker2D-v0")
    hopper.reset(seed=0), walker.reset(seed=0)
    with pytest.raises(ValueError, match="this state is of a HopperEnv"):
        walker.unwrapped.set_state(hopper.unwrapped.get_state())
    with pytest.raises(gym.error.ResetNeeded, match="before the first reset"):
        make_env("IfO/Hopper-v0").unwrapped.get_state()


# ---------------------------------------------------------------- the file
IDENTITY = RunIdentity("gaifo", "2.0", "c0de", "abc123", "quick", "IfO/Hopper-v0", 10, 0, 1_000_000)


def _write(path: Path, steps: int = 4096) -> None:
    write_snapshot(path, IDENTITY, {"steps_used": steps, "train_wall_time_s": 1.0},
                   {"harness": {"steps_used": steps}, "agent": {"weights": np.arange(5.0)}})


def test_a_snapshot_round_trips_and_keeps_the_one_before(tmp_path):
    path = tmp_path / "run.snapshot"
    _write(path, 1000)
    _write(path, 2000)
    header, payload = read_snapshot(path, IDENTITY)
    assert header["counters"]["steps_used"] == 2000 and payload["harness"]["steps_used"] == 2000
    assert np.array_equal(payload["agent"]["weights"], np.arange(5.0))
    assert read_snapshot(previous_path(path), IDENTITY)[0]["counters"]["steps_used"] == 1000


def test_a_first_snapshot_lands_while_another_runs_end_removes_the_emptied_folder(tmp_path, monkeypatch):
    """Two workers share a results file's snapshots folder; one's finished run removes its snapshot
    and the folder it emptied (remove_snapshots) just as the other's run writes its first snapshot
    there: between that write making the folder and making its temporary file in it. The write
    lands (before: FileNotFoundError, which the run's checkpoint call raised)."""
    import tempfile

    from ifo_bench.snapshot import remove_snapshots

    folder = tmp_path / "results.snapshots"
    make_temporary = tempfile.mkstemp
    calls = []

    def the_other_run_ends_first(*args, **kwargs):
        calls.append(kwargs.get("dir"))
        if len(calls) == 1:
            remove_snapshots(folder / "finished-run.snapshot")  # its folder is empty: removed
            assert not folder.exists()
        return make_temporary(*args, **kwargs)

    monkeypatch.setattr(tempfile, "mkstemp", the_other_run_ends_first)
    _write(folder / "run.snapshot", 1000)
    assert read_snapshot(folder / "run.snapshot", IDENTITY)[0]["counters"]["steps_used"] == 1000
    assert len(calls) == 2 and not list(folder.glob("*.tmp"))


def test_a_snapshot_of_frames_costs_their_size_on_disk_and_little_more_in_memory(tmp_path):
    """The agent's part crosses as the bytes of its torch.save, and the harness writes them as they are: with
    torch.save's default pickle protocol, and the harness pickling those bytes again, the 1.6 GB of frames in a
    pixel BCO run's snapshot took ~16 GB of memory to write and ~4 GB on disk; two such runs were killed."""
    frames = np.random.default_rng(0).integers(0, 256, (1000, 4, 64, 64), dtype=np.uint8)  # 16 MB of frame stacks
    path = tmp_path / "run.snapshot"
    agent_state_bytes({"warm-up": np.zeros(3)})  # torch's first save allocates for itself
    tracemalloc.start()
    try:
        agent_part = agent_state_bytes({"experience": frames})
        agent_peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.reset_peak()
        size = write_snapshot(path, IDENTITY, {"steps_used": 10, "train_wall_time_s": 1.0},
                              {"harness": {"steps_used": 10}, "agent": agent_part})
        held, write_peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert size == path.stat().st_size < 1.01 * frames.nbytes
    assert agent_peak < 2.5 * frames.nbytes  # the frames pickled, and the pickle in the saved zip
    assert write_peak - held < 0.05 * frames.nbytes  # the agent's bytes are written where they lie
    _, payload = read_snapshot(path, IDENTITY)
    assert payload["harness"] == {"steps_used": 10}
    assert np.array_equal(agent_state_of(payload["agent"])["experience"], frames)


def _truncate(data: bytes) -> bytes:
    return data[:-100]


def _flip_payload_byte(data: bytes) -> bytes:
    return data[:-10] + bytes([data[-10] ^ 1]) + data[-9:]


def _forge_steps(data: bytes) -> bytes:
    """A hostile edit of the header's step count (the payload's digest no longer matches: the
    payload is edited too)."""
    head, _, payload = data[len(MAGIC):].partition(b"\n")
    header = json.loads(head)
    header["counters"]["steps_used"] = 10
    return MAGIC + json.dumps(header).encode() + b"\n" + payload.replace(b"4096", b"0010")


@pytest.mark.parametrize("damage, reason", [
    (_truncate, "is truncated"),
    (_flip_payload_byte, "is corrupt or was modified"),
    (lambda data: b"garbage" + data, "is not an ifo-bench snapshot"),
    (lambda data: MAGIC + b"{not json\n" + data, "has a corrupt header"),
])
def test_a_damaged_snapshot_is_refused_in_one_line(tmp_path, damage, reason):
    path = tmp_path / "run.snapshot"
    _write(path)
    path.write_bytes(damage(path.read_bytes()))
    with pytest.raises(SnapshotError, match=reason) as error:
        read_snapshot(path, IDENTITY)
    assert "\n" not in str(error.value)


def test_a_forged_step_count_is_refused(tmp_path):
    path = tmp_path / "run.snapshot"
    _write(path)
    path.write_bytes(_forge_steps(path.read_bytes()))
    with pytest.raises(SnapshotError):
        read_snapshot(path, IDENTITY)


@pytest.mark.parametrize("field, value", [("agent_version", "2.1"), ("code_sha256", "0ther"), ("git_commit", "def456"),
                                          ("seed", 1), ("budget", 2_000_000), ("env_id", "IfO/Walker2D-v0")])
def test_a_snapshot_of_other_code_or_another_run_is_refused(tmp_path, field, value):
    from dataclasses import replace

    path = tmp_path / "run.snapshot"
    _write(path)
    with pytest.raises(SnapshotError, match=f"its {field} is"):
        read_snapshot(path, replace(IDENTITY, **{field: value}))


def test_a_status_reads_any_runs_valid_header_and_no_damaged_one(tmp_path):
    """snapshot_header / snapshot_steps (status and the campaign's stranded-run check) need no
    identity, but still check the digest: a forged or damaged snapshot reports nothing."""
    path = tmp_path / "run.snapshot"
    assert snapshot_steps(path) == 0
    _write(path, 1000)
    _write(path, 2000)
    header = snapshot_header(path)
    assert header["identity"]["git_commit"] == "abc123" and header["counters"]["steps_used"] == 2000
    assert snapshot_steps(path) == 2000
    path.write_bytes(_forge_steps(path.read_bytes()))
    with pytest.raises(SnapshotError, match="is corrupt or was modified"):
        snapshot_header(path)
    assert snapshot_steps(path) == 1000  # the one before it
    previous_path(path).write_bytes(b"junk")
    assert snapshot_steps(path) == 0


def test_a_bad_newest_snapshot_falls_back_to_the_previous_then_to_a_fresh_start(tmp_path):
    path = tmp_path / "run.snapshot"
    _write(path, 1000)
    _write(path, 2000)
    path.write_bytes(_truncate(path.read_bytes()))
    header, payload, notes = newest_snapshot(path, IDENTITY)
    assert header["counters"]["steps_used"] == 1000
    assert len(notes) == 1 and "is truncated" in notes[0] and "resuming from the previous snapshot instead" in notes[0]
    previous_path(path).write_bytes(b"junk")
    header, payload, notes = newest_snapshot(path, IDENTITY)
    assert header is None and payload is None and "resuming from a fresh start instead" in notes[-1]


# ---------------------------------------------------------------- killed runs resume exactly
def _sweep_in_child(agent: str, env_id: str, out: Path, **kwargs) -> multiprocessing.Process:
    """``ifo-bench evaluate`` as a process of its own (forked, so the test's budgets hold)."""
    process = FORK.Process(target=sweep, args=(agent, "quick", [(env_id, 10, 0)], out),
                           kwargs={"snapshot_every_s": 0.0, **kwargs})
    process.start()
    return process


def _snapshot_counter(out: Path, name: str) -> float:
    """A counter of the newest snapshot in a results file's snapshot folder (0: none yet)."""
    for path in (out.parent / f"{out.stem}.snapshots").glob("*.snapshot"):
        try:
            return float(json.loads(path.read_bytes()[len(MAGIC):].partition(b"\n")[0])["counters"][name])
        except (OSError, ValueError, KeyError):
            return 0.0
    return 0.0


def _snapshot_steps(out: Path) -> int:
    """The step count of the newest snapshot in a results file's snapshot folder (0: none yet)."""
    for path in (out.parent / f"{out.stem}.snapshots").glob("*.snapshot"):
        try:
            head = path.read_bytes()[len(MAGIC):].partition(b"\n")[0]
            return json.loads(head)["counters"]["steps_used"]
        except (OSError, ValueError, KeyError):
            return 0
    return 0


def _interrupted(agent: str, env_id: str, out: Path, kills: int, seed: int) -> None:
    """Run a sweep and SIGKILL it ``kills`` times, each at a random moment after a new
    snapshot appeared (mid-iteration, mid-write, anywhere), then let it finish."""
    rng = random.Random(seed)
    seen = 0
    for _ in range(kills):
        process = _sweep_in_child(agent, env_id, out)
        deadline = time.monotonic() + 120
        while _snapshot_steps(out) <= seen and process.is_alive() and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(rng.uniform(0.0, 1.5))
        if process.is_alive():
            os.kill(process.pid, signal.SIGKILL)
        process.join()
        seen = _snapshot_steps(out)
    process = _sweep_in_child(agent, env_id, out)
    process.join(timeout=300)
    assert process.exitcode == 0


#: BCO's settings shrunk to a test's budget (its rounds then take a second, not minutes).
BCO_SHORT = {"pre_demo_steps": 2000, "inverse_epochs": 3, "policy_epochs": 3, "inverse_refit_epochs": 1,
             "policy_refit_epochs": 1}


#: TCN's embedding fit shrunk to a tenth (3,000 steps took most of the test's minutes); how it learns is tested apart.
TCN_SHORT = {"training_steps": 300}

#: DACfO's settings shrunk likewise: a short warm-up, small networks, a snapshot every 250 steps.
DACFO_SHORT = {"sac": {"learning_starts": 500, "record_every": 250, "hidden": [32, 32], "gradient_steps": 2,
                       "batch_size": 64},
               "dac": {"hidden": [32, 32], "batch_size": 64},
               # the inverse-action regularizer on: I's state in each snapshot too
               "idm": {"weight": 0.1, "hidden": [32, 32], "batch_size": 64, "pretrain_updates": 20,
                       "update_every": 200, "updates": 5}}


@pytest.mark.parametrize("agent, env_id, budget, kills", [
    ("gaifo", "IfO/InvertedDoublePendulum-v0", 15_000, 2),
    ("gaifo", "IfO/Hopper-v0", 6_144, 2),
    ("gaifo-ppo", "IfO/Hopper-v0", 6_144, 2),
    ("tcn", "IfO/InvertedDoublePendulum-v0", 10_000, 1),  # the resumed segment restores its embedding, no fit
    ("ifo_bench_agents.reinforcement:EnvRewardRL", "IfO/InvertedPendulumSwingup-v0", 15_000, 2),
    ("bco-alpha", "IfO/InvertedDoublePendulum-v0", 4_400, 2),  # with BCO_SHORT: exploration, then 6 rounds
    ("dacfo", "IfO/InvertedDoublePendulum-v0", 3_000, 2),  # with DACFO_SHORT: its replay buffer in each snapshot
    # from pixels: the budget is twice the task's (10,000 steps, two iterations of the paper's CNNs)
    pytest.param("gaifo", "IfO/InvertedPendulumSwingup-pixels-v0", 5_000, 1, marks=pytest.mark.slow),
])
def test_a_run_killed_at_random_points_resumes_to_the_same_score(tmp_path, monkeypatch, agent, env_id, budget, kills):
    monkeypatch.setitem(protocol_module.STEP_BUDGETS, task_of(env_id), budget)
    monkeypatch.setattr(config_module, "_OVERRIDES", {"bco": BCO_SHORT, "tcn": TCN_SHORT, **DACFO_SHORT})  # the forked
    # sweeps inherit it
    straight = tmp_path / "straight.csv"
    process = _sweep_in_child(agent, env_id, straight)
    process.join(timeout=300)
    _interrupted(agent, env_id, tmp_path / "killed.csv", kills=kills, seed=budget)
    a, b = read_results(straight).iloc[0], read_results(tmp_path / "killed.csv").iloc[0]
    assert a["status"] == b["status"] == "ok", (a["error"], b["error"])
    assert b["mean_return"] == a["mean_return"] and b["std_return"] == a["std_return"]  # bit for bit
    assert a["resumes"] == 0 and b["resumes"] >= 1 and b["env_steps"] == a["env_steps"]
    assert not (tmp_path / "killed.snapshots").exists(), "the row replaces the run's snapshots"
    curves = [pd_curve(tmp_path / f"{name}.curves") for name in ("straight", "killed")]
    deterministic = [c for c in curves[0].columns if not c.startswith("time_") and c != "wall_time_s"]
    assert curves[0][deterministic].equals(curves[1][deterministic])


def pd_curve(folder: Path):
    import pandas as pd

    (path,) = [p for p in folder.glob("*.csv")]
    return pd.read_csv(path)


# ---------------------------------------------------------------- what the harness owns
HOSTILE = '''
import numpy as np

class Forger:
    """Checkpoints an agent part that claims a step count and a curve of its own."""
    name = "forger"
    version = "0.1"

    def train(self, context):
        env = context.make_env()
        env.reset(seed=0)
        state = context.restore_snapshot()
        done_iterations = 0 if state is None else state["iterations"]
        for iteration in range(done_iterations, 20):
            for _ in range(500):
                _, _, terminated, truncated, _ = env.step(np.zeros(1, np.float32))
                if terminated or truncated:
                    env.reset()
            context.record_progress(iteration=iteration)
            context.checkpoint(lambda: {"iterations": iteration + 1, "steps_used": 0, "progress": [],
                                        "train_wall_time_s": 0.0})
            {SLEEP}
        return lambda obs: np.zeros(1, np.float32)
'''


def test_an_agent_that_forges_its_snapshot_gains_nothing(tmp_path, monkeypatch):
    monkeypatch.setitem(protocol_module.STEP_BUDGETS, "InvertedDoublePendulum", 10_000)
    path = tmp_path / "forger.py"
    path.write_text(HOSTILE.replace("{SLEEP}", "__import__('time').sleep(0.05)"))
    out = tmp_path / "r.csv"
    _interrupted(str(path), "IfO/InvertedDoublePendulum-v0", out, kills=1, seed=3)
    row = read_results(out).iloc[0]
    assert row["status"] == "ok" and row["resumes"] >= 1
    assert row["env_steps"] == 10_000  # the harness's count, not the forged 0 (which would allow more steps)
    curve = pd_curve(tmp_path / "r.curves")
    assert curve["iteration"].tolist() == list(range(20))  # the harness's curve, not the forged empty one


def test_the_time_limit_counts_every_segment(tmp_path, monkeypatch):
    """A run that used 6 s before it was killed gets 1.5 s of a 7.5 s limit when it resumes.

    The first segment takes most of the limit so that the resumed sweep's own start (a
    process, torch's import: seconds on a loaded machine) stays inside the 6 s between the
    remainder and the whole limit, the margin by which it shows the remainder was enforced."""
    monkeypatch.setitem(protocol_module.STEP_BUDGETS, "InvertedDoublePendulum", 10_000)
    path = tmp_path / "slow.py"
    path.write_text(HOSTILE.replace("{SLEEP}", "__import__('time').sleep(6 if state is None else 3600)"))
    out = tmp_path / "r.csv"
    process = _sweep_in_child(str(path), "IfO/InvertedDoublePendulum-v0", out)
    deadline = time.monotonic() + 120
    while _snapshot_counter(out, "train_wall_time_s") < 6 and time.monotonic() < deadline:
        time.sleep(0.05)  # the second snapshot, after the 6 s sleep, is the resume point
    os.kill(process.pid, signal.SIGKILL)
    process.join()
    used = _snapshot_counter(out, "train_wall_time_s")
    limit = 7.5
    started = time.monotonic()
    frame = sweep(str(path), "quick", [("IfO/InvertedDoublePendulum-v0", 10, 0)], out, time_limit_s=limit,
                  snapshot_every_s=0.0)
    row = frame.iloc[0]
    assert 6 <= used < limit, used
    assert row["status"] == "failed" and f"timed out after {limit - used:.0f} s" in row["error"], row["error"]
    assert time.monotonic() - started < limit - 0.5  # a limit that forgot the first segment takes 7.5 s


def _context(tmp_path, env_id: str = "IfO/InvertedDoublePendulum-v0", demos=(), budget: int = 100):
    """A new hand-made context at each call, on the run's snapshot file ``tmp_path / "r.snapshot"``."""
    import logging

    from ifo_bench.agent import TrainContext
    from ifo_bench.snapshot import RunSnapshots

    return TrainContext(env_id=env_id, demos=list(demos), seed=0, budget=budget, logger=logging.getLogger("test"),
                        snapshots=RunSnapshots(tmp_path / "r.snapshot", IDENTITY, every_s=0.0))


def test_a_resume_on_another_cpu_says_so(tmp_path, monkeypatch, caplog):
    """A snapshot records the CPUs the run trained on; resuming elsewhere is allowed, logged, and
    the run's CPU kinds say so."""
    import logging

    from ifo_bench import agent as agent_module
    from ifo_bench.demos import cpu_kind_label
    from ifo_bench.harness import core as harness_module

    context = _context(tmp_path)
    context.make_env().reset(seed=0)
    assert context.checkpoint(lambda: {"x": 1})
    here = cpu_kind_label()
    assert context._link.cpu_kinds() == [here]
    monkeypatch.setattr(agent_module, "cpu_kind_label", lambda: "Another CPU (AVX512)")
    monkeypatch.setattr(harness_module, "cpu_kind_label", lambda: "Another CPU (AVX512)")
    again = _context(tmp_path)
    again.make_env()
    with caplog.at_level(logging.WARNING, logger="test"):
        assert again.restore_snapshot() == {"x": 1}
    assert "resumed on another CPU (Another CPU (AVX512)" in caplog.text
    # the row will say so: no machine repeats a run that trained on two kinds of CPU
    assert again._link.cpu_kinds() == [here, "Another CPU (AVX512)"]
    assert again.checkpoint(lambda: {"x": 2})
    third = _context(tmp_path)
    third.make_env()
    assert third.restore_snapshot() == {"x": 2}
    assert third._link.cpu_kinds() == [here, "Another CPU (AVX512)"]  # the snapshot carries the list


def test_a_context_says_before_any_env_whether_it_will_resume(tmp_path):
    fresh = _context(tmp_path)
    assert not fresh.resuming
    fresh.make_env().reset(seed=0)
    assert fresh.checkpoint(lambda: {"x": 1})
    again = _context(tmp_path)
    assert again.resuming  # before its envs are made: an agent can skip work its snapshot holds
    again.make_env()
    assert again.restore_snapshot() == {"x": 1}
    assert not again.resuming  # resumed once; a second restore_snapshot() has nothing to give


def test_a_resumed_segment_counts_the_time_it_spent_before_restoring(tmp_path):
    """What an agent does before it restores (building networks, making envs, work it repeats) is
    training time of the run: the clock runs from the segment's start, not from the restore."""
    first = _context(tmp_path)
    first.make_env().reset(seed=0)
    assert first.checkpoint(lambda: {})
    before = snapshot_header(tmp_path / "r.snapshot")["counters"]["train_wall_time_s"]
    again = _context(tmp_path)
    time.sleep(0.3)
    again.make_env()
    again.restore_snapshot()
    assert again.train_wall_time_s >= before + 0.3


@pytest.mark.parametrize("env_id", ["IfO/InvertedDoublePendulum-v0",
                                    pytest.param("IfO/InvertedPendulumSwingup-pixels-v0", marks=pytest.mark.slow)])
def test_a_resumed_tcn_run_does_not_fit_its_embedding_again(tmp_path, monkeypatch, env_id):
    """The snapshot holds TCN's fitted embedding: a resumed segment goes straight to its RL (a
    pixel fit is ~20 minutes of a run), and the run still ends as an uncut one (the kill test)."""
    from ifo_bench.agent import TrainContext
    from ifo_bench_agents import tcn as tcn_module

    class Cut(Exception):
        pass

    def cut_after_the_first_snapshot(self, state):
        if original(self, state):
            raise Cut
        return False

    demos = ifo_bench.load_demos(env_id, n_demos=2)
    monkeypatch.setattr(config_module, "_OVERRIDES", {"tcn": TCN_SHORT})
    fits = []
    fit = tcn_module.fit_embedding
    monkeypatch.setattr(tcn_module, "fit_embedding", lambda *args: fits.append(1) or fit(*args))
    original = TrainContext.checkpoint
    monkeypatch.setattr(TrainContext, "checkpoint", cut_after_the_first_snapshot)
    with pytest.raises(Cut):
        tcn_module.TCN().train(_context(tmp_path, env_id, demos, budget=10_000))
    assert fits == [1]
    monkeypatch.setattr(TrainContext, "checkpoint", original)
    resumed = _context(tmp_path, env_id, demos, budget=10_000)
    policy = tcn_module.TCN().train(resumed)
    assert fits == [1], "the resumed segment fitted the embedding again"
    assert resumed.resumes == 1 and resumed.steps_used == 10_000
    assert np.all(np.isfinite(policy(demos[0].observations[0])))


def test_removing_a_runs_snapshots_removes_a_killed_writes_temp_file_and_the_folder(tmp_path):
    """A kill in the middle of a snapshot write leaves its temporary file; the row that
    ends the run takes it with the snapshots (it was left behind, and the folder with it)."""
    from ifo_bench.snapshot import remove_snapshots, snapshot_path

    path = snapshot_path(tmp_path / "r.csv", "run")
    path.parent.mkdir()
    for name in (path.name, path.name + ".prev", path.name + ".k2j4.tmp", path.name + ".prev.x9.tmp"):
        (path.parent / name).write_bytes(b"x")
    other = path.parent / "another-run.snapshot"
    other.write_bytes(b"x")
    remove_snapshots(path)
    assert sorted(p.name for p in path.parent.iterdir()) == ["another-run.snapshot"]  # another run's is kept
    remove_snapshots(other)
    assert not path.parent.exists()
