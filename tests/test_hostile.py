"""ifo-bench under hostile or careless input: the promises, one test each.

- Agent names and versions follow one rule (letters, digits, ``. _ -``; ``+`` in versions),
  checked when the agent is resolved and when rows are submitted, so nothing an agent calls
  itself can break the terminal, a Markdown table, a CSV cell or a file path.
- Text from agents (error messages) is printed escaped: rich markup in it is shown, not run.
- ``submit`` refuses, naming the row and the column, what it once coerced (a seed ``zero``,
  ``n_demos`` 10.7, ``env_steps`` ``lots``, negative steps or times, ``uses_expert_actions``
  ``maybe``, an empty name: the table of ``test_bad_rows_are_refused_naming_row_and_reason``
  in ``tests/test_leaderboard.py``), a missing file and an oversized one; a refusal changes
  nothing.
- The record is read strictly: a truncated or corrupt ``leaderboard.csv`` is refused with how
  to restore it from git; versions such as ``1.10`` stay text (curves still match their rows).
- A modified frozen expert is refused (``tests/test_experts_and_scores.py``).
- Envs: a huge action gives a finite reward; stepping a terminated episode or a closed env
  raises Gymnasium's error with what to do; a deep copy or pickle is a new, independent env;
  empty frame sizes are refused.
"""

from __future__ import annotations

import os
import platform
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from ifo_bench.agent import resolve_agent
from ifo_bench.cli import main
from ifo_bench.curves import read_curves, write_curve
from ifo_bench.harness import sandbox
from ifo_bench.record import read_record, submit
from ifo_bench.results import ResultsError, read_results, write_results
from ifo_bench.scoring import normalized_score
from shipped import CHEAP_ENV_ID

CHEAP_TASK = CHEAP_ENV_ID.split("/")[1].removesuffix("-v0")


def agent_file(tmp_path, name: str, body: str = "return lambda obs: np.zeros(1, dtype=np.float32)",
               version: str = "1") -> str:
    path = tmp_path / "hostile_agent.py"
    path.write_text(textwrap.dedent(f"""
        import numpy as np

        class Hostile:
            name = {name!r}
            version = {version!r}

            def train(self, context):
                {body}
        """))
    return str(path)


# ---------------------------------------------------------------- names and printed text
@pytest.mark.parametrize("name", ["[/bold]", "[/x]evil", "=HYPERLINK(1)", "a|b", "two\nlines", "../../../tmp/x", "",
                                  "x" * 65, "spaced name"])
def test_agent_names_outside_the_rule_are_refused_at_resolution(tmp_path, name, capsys):
    with pytest.raises(ValueError, match="agent name .* is not allowed"):
        resolve_agent(agent_file(tmp_path, name))
    out = tmp_path / "r.csv"
    assert (
        main(["evaluate", agent_file(tmp_path, name), "--tasks", CHEAP_TASK, "--seeds", "0", "--output", str(out)]) == 2
    )
    assert "is not allowed" in capsys.readouterr().out
    assert not out.exists(), "nothing was run or written"


def test_a_version_outside_the_rule_is_refused(tmp_path):
    with pytest.raises(ValueError, match="agent version"):
        resolve_agent(agent_file(tmp_path, "fine", version="1.0 [red]"))
    assert resolve_agent(agent_file(tmp_path, "fine", version="2.0+local")).version == "2.0+local"


def test_markup_in_an_agents_error_is_printed_not_interpreted(tmp_path, capsys):
    path = agent_file(tmp_path, "marked", body="raise RuntimeError('[/bold] and [/x]evil')")
    out = tmp_path / "r.csv"
    assert main(["evaluate", path, "--tasks", CHEAP_TASK, "--seeds", "0", "--output", str(out)]) == 1
    assert "[/bold] and [/x]evil" in capsys.readouterr().out
    assert read_results(out)["status"].tolist() == ["failed"]


# ---------------------------------------------------------------- submit refuses, never coerces
@pytest.fixture(scope="module")
def good_results(tmp_path_factory):
    directory = tmp_path_factory.mktemp("hostile")
    out = directory / "random.csv"
    assert main(["evaluate", "random", "--tasks", CHEAP_TASK, "--seeds", "0", "1", "--output", str(out)]) == 0
    return out


def _raw(path) -> pd.DataFrame:
    return pd.read_csv(path, dtype=str, keep_default_na=False)


def test_submit_refuses_a_missing_an_empty_a_folder_and_an_oversized_file(tmp_path, good_results, monkeypatch, capsys):
    from ifo_bench import record

    board = tmp_path / "leaderboard.csv"
    with pytest.raises(ResultsError, match="no results file"):
        submit(tmp_path / "missing.csv", board)
    assert main(["submit", str(tmp_path / "missing.csv"), "--leaderboard", str(board)]) == 2
    assert "no results file" in capsys.readouterr().out
    (tmp_path / "empty.csv").write_text("")
    with pytest.raises(ResultsError, match="is empty"):
        submit(tmp_path / "empty.csv", board)
    with pytest.raises(ResultsError, match="no results file"):
        submit(tmp_path, board)
    monkeypatch.setattr(record, "MAX_SUBMISSION_BYTES", 100)
    with pytest.raises(ResultsError, match="over the 0 MiB a submission may have"):
        submit(good_results, board)
    assert not board.exists()


# ---------------------------------------------------------------- the record, read strictly
def test_a_truncated_or_corrupt_record_is_refused_with_how_to_restore_it(tmp_path, good_results, capsys):
    board = tmp_path / "leaderboard.csv"
    write_results(board, read_results(good_results))
    text = board.read_text()
    board.write_text(text[: len(text) - 40])  # a write cut short: half a line
    with pytest.raises(ResultsError, match="record is corrupt.*git checkout"):
        read_record(board)
    assert main(["leaderboard", "--leaderboard", str(board)]) == 2
    assert "git checkout" in capsys.readouterr().out
    frame = _raw(good_results)
    frame.loc[0, "normalized_score"] = "n/a"
    frame.to_csv(board, index=False)
    with pytest.raises(ResultsError, match="row 2, column normalized_score: 'n/a'"):
        read_record(board)
    with pytest.raises(ResultsError, match="is a folder"):
        read_results(tmp_path)


def test_versions_that_look_like_numbers_stay_text_and_keep_their_curves(tmp_path, good_results):
    frame = read_results(good_results)
    frame["agent_version"] = "1.10"
    results = tmp_path / "r.csv"
    write_results(results, frame)
    assert read_results(results)["agent_version"].tolist() == ["1.10", "1.10"]
    row = read_results(results).iloc[0].to_dict()
    write_curve(results, row, [{"env_steps": 1, "wall_time_s": 0.1, "train_return": 0.0}])
    assert len(read_curves(results)) == 1, "the curve of version 1.10 is found (not looked up as 1.1)"


# ---------------------------------------------------------------- env edge cases
def test_a_huge_action_gives_a_finite_reward(make_env):
    import numpy as np

    env = make_env("IfO/Hopper-v0")
    env.reset(seed=0)
    _, reward, *_ = env.step(np.full(3, 1e30, dtype=np.float32))
    assert np.isfinite(reward)


def test_stepping_after_the_episode_ended_or_after_close_says_what_to_do():
    import gymnasium as gym
    import numpy as np

    import ifo_bench

    env = ifo_bench.make("IfO/InvertedDoublePendulum-v0")
    env.reset(seed=0)
    terminated = False
    while not terminated:
        _, _, terminated, _, _ = env.step(np.ones(1, dtype=np.float32))  # pushes the poles over
    with pytest.raises(gym.error.ResetNeeded, match="after the episode terminated"):
        env.step(np.zeros(1, dtype=np.float32))
    env.reset(seed=1)
    env.step(np.zeros(1, dtype=np.float32))  # a reset starts a new episode
    env.close()
    with pytest.raises(gym.error.ClosedEnvironmentError, match="was closed.*gym.make"):
        env.reset()


@pytest.mark.parametrize("how", ["deepcopy", "pickle"])
def test_a_copied_env_is_independent_of_the_original(how, make_env):
    import copy
    import pickle

    import numpy as np

    env = make_env("IfO/Hopper-v0")
    env.reset(seed=0)
    twin = make_env("IfO/Hopper-v0")
    twin.reset(seed=0)
    clone = copy.deepcopy(env) if how == "deepcopy" else pickle.loads(pickle.dumps(env))
    clone.reset(seed=5)
    for _ in range(20):
        clone.step(np.ones(3, dtype=np.float32))
    clone.close()
    action = np.full(3, 0.5, dtype=np.float32)
    assert np.array_equal(env.step(action)[0], twin.step(action)[0]), "the copy moved the original"


@pytest.mark.parametrize("argument", ["frame_size", "frame_stack"])
def test_empty_frames_are_refused(argument):
    import gymnasium as gym

    with pytest.raises(ValueError, match=f"{argument} must be a positive integer, got 0"):
        gym.make("IfO/Hopper-pixels-v0", **{argument: 0})


# ---------------------------------------------------------------- runs that crash or hang
def _agent_module(tmp_path, body: str) -> str:
    path = tmp_path / "runaway.py"
    path.write_text(textwrap.dedent(f"""
        import os
        import time
        import numpy as np

        class Runaway:
            name = "runaway"
            version = "1"

            def train(self, context):
                if context.seed == 0:
                    {body}
                return lambda obs: np.zeros(1, dtype=np.float32)
        """))
    return str(path)


@pytest.mark.parametrize("workers, body, error", [
    (1, "os._exit(3)", "agent's process ended without a word (exit code 3)"),
    (2, "os._exit(3)", "agent's process ended without a word (exit code 3)"),
    (1, "os.kill(os.getppid(), 9)", "ended without a result"),  # the harness's process of the run killed
])
def test_a_run_that_kills_its_process_is_a_failed_row_and_the_sweep_goes_on(tmp_path, workers, body, error):
    from ifo_bench.evaluate import sweep

    out = tmp_path / "r.csv"
    frame = sweep(_agent_module(tmp_path, body), "quick", [(CHEAP_ENV_ID, 10, 0), (CHEAP_ENV_ID, 10, 1)], out,
                  workers=workers).set_index("seed")
    assert frame.loc[0, "status"] == "failed" and error in frame.loc[0, "error"], frame.loc[0, "error"]
    assert frame.loc[1, "status"] == "ok", "the run beside it keeps its result"


def test_a_run_that_hangs_is_stopped_at_its_time_limit(tmp_path):
    from ifo_bench.evaluate import sweep

    out = tmp_path / "r.csv"
    frame = sweep(_agent_module(tmp_path, "time.sleep(3600)"), "quick", [(CHEAP_ENV_ID, 10, 0), (CHEAP_ENV_ID, 10, 1)],
                  out, time_limit_s=3).set_index("seed")
    assert frame.loc[0, "status"] == "failed" and "timed out after 3 s" in frame.loc[0, "error"]
    assert 3 <= frame.loc[0, "wall_time_s"] < 30
    assert frame.loc[1, "status"] == "ok"


@pytest.mark.parametrize("body", ["os.kill(os.getppid(), 9)", "time.sleep(3600)"])
def test_a_run_killed_or_stopped_leaves_no_folder_in_the_temporary_folder(tmp_path, monkeypatch, body):
    """A run's own temporary folder (its step ledger and the agent's TMPDIR, where an agent may
    leave gigabytes) goes with the run, also when its process was killed or stopped at its
    time limit and could not remove it itself."""
    from ifo_bench.evaluate import sweep

    temporary = tmp_path / "tmp"
    temporary.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(temporary))  # the runs' processes are forks: they use it too
    frame = sweep(_agent_module(tmp_path, body), "quick", [(CHEAP_ENV_ID, 10, 0), (CHEAP_ENV_ID, 10, 1)],
                  tmp_path / "r.csv", time_limit_s=5).set_index("seed")
    assert list(frame["status"]) == ["failed", "ok"]
    assert not list(temporary.iterdir()), "left behind: " + ", ".join(p.name for p in temporary.iterdir())


def test_a_sweep_removes_the_folders_of_runs_killed_with_an_earlier_sweep(tmp_path, monkeypatch):
    from ifo_bench.evaluate import sweep

    temporary = tmp_path / "tmp"
    temporary.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(temporary))
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    host = platform.node()
    killed = temporary / f"ifo-bench-ledger-{gone.pid}-{host}-abc123"  # a run's, killed with its sweep
    (killed / "tmp").mkdir(parents=True)
    (killed / "tmp" / "agent-data.bin").write_bytes(b"x" * 1000)
    running = temporary / f"ifo-bench-ledger-{os.getpid()}-{host}-def456"  # a live process's run
    running.mkdir()
    elsewhere = temporary / f"ifo-bench-ledger-{gone.pid}-another-host-ghi789"  # a temporary folder shared by hosts
    elsewhere.mkdir()
    unknown = temporary / "ifo-bench-ledger-old_name"  # named before the pid was in the name: whose, unknown
    unknown.mkdir()
    frame = sweep("random", "quick", [(CHEAP_ENV_ID, 10, 0)], tmp_path / "r.csv")
    assert list(frame["status"]) == ["ok"]
    assert sorted(p.name for p in temporary.iterdir()) == sorted([running.name, elsewhere.name, unknown.name])


def test_every_protocol_gives_each_run_a_generous_time_limit():
    from ifo_bench.protocol import PROTOCOLS

    # the reference agents take about 10 minutes per million steps on one core
    for protocol in PROTOCOLS.values():
        for env_id in protocol.env_ids:
            assert protocol.time_limit_s(env_id) >= max(600, 10 * 600 * protocol.budget(env_id) / 1e6)


# ---------------------------------------------------------------- the frozen data claims what it holds
@pytest.fixture()
def demo_copy(tmp_path):
    import shutil

    from ifo_bench.demos import _dir

    for name in ("InvertedDoublePendulum.json", "InvertedDoublePendulum.npz"):
        shutil.copy2(_dir(None) / name, tmp_path / name)
    return tmp_path


@pytest.mark.parametrize("tamper, message", [
    (lambda m: m.pop("files"), "key 'files' should be a dict, is missing"),
    (lambda m: m.update(lengths="many"), "key 'lengths' should be a list, is a str"),
    (lambda m: m.update(seeds=[7] * len(m["seeds"])), "seeds are not the demo seeds"),
    (lambda m: m["expert"].pop("sha256"), "'expert' lacks its 'sha256'"),
])
def test_a_malformed_manifest_is_refused_naming_the_key(demo_copy, tamper, message):
    import json

    from ifo_bench.demos import DemoIntegrityError, verify_task

    path = demo_copy / "InvertedDoublePendulum.json"
    manifest = json.loads(path.read_text())
    tamper(manifest)
    path.write_text(json.dumps(manifest))
    with pytest.raises(DemoIntegrityError, match=message):
        verify_task("InvertedDoublePendulum", demo_copy)


def test_a_manifest_that_is_not_an_object_or_not_utf8_is_refused(demo_copy):
    from ifo_bench.demos import DemoIntegrityError, verify_task

    path = demo_copy / "InvertedDoublePendulum.json"
    path.write_text("[1, 2, 3]")
    with pytest.raises(DemoIntegrityError, match="is a JSON list, not an object"):
        verify_task("InvertedDoublePendulum", demo_copy)
    path.write_bytes(b"\xff\xfe{}")
    with pytest.raises(DemoIntegrityError, match="not valid UTF-8 JSON"):
        verify_task("InvertedDoublePendulum", demo_copy)


def test_a_demo_file_with_short_arrays_is_refused_even_with_a_matching_hash(demo_copy):
    import json

    import numpy as np

    from ifo_bench.demos import ARRAYS, DemoIntegrityError, verify_task
    from ifo_bench.fileio import deterministic_npz_bytes, sha256_of

    npz = demo_copy / "InvertedDoublePendulum.npz"
    with np.load(npz) as data:
        arrays = {k: data[k] for k in ARRAYS}
    arrays["observations"] = arrays["observations"][:-5]  # short observations
    npz.write_bytes(deterministic_npz_bytes(arrays))
    manifest_path = demo_copy / "InvertedDoublePendulum.json"
    manifest = json.loads(manifest_path.read_text())
    manifest["files"] = {npz.name: sha256_of(npz)}  # the hash matches the tampered file
    manifest_path.write_text(json.dumps(manifest))
    with pytest.raises(DemoIntegrityError, match="observations has .* rows, the lengths need"):
        verify_task("InvertedDoublePendulum", demo_copy)


def test_an_agent_file_with_a_syntax_error_or_a_missing_class_gets_one_line(tmp_path, capsys):
    bad = tmp_path / "broken.py"
    bad.write_text("class X:\n    def train(self, c:\n")
    assert main(["evaluate", str(bad)]) == 2
    assert "has a syntax error at line 2" in capsys.readouterr().out
    assert main(["evaluate", "ifo_bench_agents.adversarial:Missing"]) == 2
    assert "has no 'Missing'; its classes: " in capsys.readouterr().out


# ---------------------------------------------------------------- the budget holds in every process
CHEATS = {
    "async vector env of budgeted envs": """
        import gymnasium as gym
        envs = gym.vector.AsyncVectorEnv([context.make_env for _ in range(2)])
        envs.reset(seed=0)
        for _ in range(300):
            envs.step(envs.action_space.sample())
        envs.close()""",
    "make_vec async": """
        import gymnasium as gym
        envs = gym.make_vec(context.env_id, num_envs=2, vectorization_mode="async")
        envs.reset(seed=0)
        for _ in range(300):
            envs.step(envs.action_space.sample())
        envs.close()""",
    "a worker process that dies with os._exit": """
        import multiprocessing, os
        import gymnasium as gym
        def work():
            env = gym.make(context.env_id)
            env.reset(seed=0)
            for _ in range(200):
                if any(env.step(env.action_space.sample())[2:4]):
                    env.reset()
            os._exit(0)
        p = multiprocessing.get_context("fork").Process(target=work)
        p.start(); p.join()""",
    "lowering the class counter": """
        import gymnasium as gym
        from ifo_bench.envs.bullet_env import BulletEnv
        env = gym.make(context.env_id)
        env.reset(seed=0)
        for _ in range(100):
            if any(env.step(env.action_space.sample())[2:4]):
                env.reset()
        BulletEnv.steps_in_process -= 100""",
}


@pytest.mark.parametrize("route", list(CHEATS))
def test_env_steps_outside_the_budget_fail_the_run_whatever_the_process(tmp_path, route):
    """The step ledger, the guard where no sandbox hides the simulator's files: the agent's
    process lifts its in-process guard (``BulletEnv.refused_here``) and steps envs of its own."""
    from ifo_bench.evaluate import sweep

    body = textwrap.indent("from ifo_bench.envs.bullet_env import BulletEnv\nBulletEnv.refused_here = None\n"
                           + textwrap.dedent(CHEATS[route]).strip(), " " * 16)
    path = tmp_path / "cheat.py"
    path.write_text(textwrap.dedent('''
        import numpy as np

        class Cheat:
            name = "cheat"
            version = "1"

            def train(self, context):
''') + body + "\n                return lambda obs: np.zeros(1, dtype=np.float32)\n")
    frame = sweep(str(path), "quick", [(CHEAP_ENV_ID, 10, 0)], tmp_path / "r.csv", sandboxed=False)
    assert frame["status"].tolist() == ["failed"], frame["error"].tolist()
    if route == "async vector env of budgeted envs":  # the workers' copies of the envs refuse to step: they die
        assert frame["env_steps"].tolist() == [0]
    else:
        assert "outside its budgeted envs" in frame["error"].iloc[0], frame["error"].iloc[0]


def test_an_honest_agent_is_not_charged_for_the_evaluation_episodes(tmp_path):
    from ifo_bench.evaluate import sweep

    frame = sweep("random", "quick", [(CHEAP_ENV_ID, 10, 0)], tmp_path / "r.csv")
    assert frame["status"].tolist() == ["ok"] and frame["env_steps"].tolist() == [0]


# ---------------------------------------------------------------- plausible values (issue 24, Deliver 6)
def test_a_manifest_of_another_task_is_refused(demo_copy):
    """Swapped manifests made the swing-up's load_demos return the double pendulum's 9-dim demos."""
    import shutil

    from ifo_bench.demos import DemoIntegrityError, _dir, load_demos

    for suffix in (".json", ".npz"):
        shutil.copy2(_dir(None) / f"InvertedPendulumSwingup{suffix}", demo_copy)
    for name in ("InvertedPendulumSwingup", "InvertedDoublePendulum"):
        for suffix in (".json", ".npz"):
            (demo_copy / f"{name}{suffix}").rename(demo_copy / f"{name}{suffix}.swap")
    for a, b in (
        ("InvertedPendulumSwingup", "InvertedDoublePendulum"),
        ("InvertedDoublePendulum", "InvertedPendulumSwingup"),
    ):
        for suffix in (".json", ".npz"):
            (demo_copy / f"{b}{suffix}.swap").rename(demo_copy / f"{a}{suffix}")
    with pytest.raises(DemoIntegrityError, match="is InvertedDoublePendulum's .* not InvertedPendulumSwingup's"):
        load_demos("IfO/InvertedPendulumSwingup-v0", directory=demo_copy)


@pytest.mark.parametrize("name", ["=cmd|' /C calc'!A0", "<script>", "train return", "", "x" * 65, "1st"])
def test_a_curve_metric_name_that_is_not_an_identifier_is_refused(name):
    import logging

    from ifo_bench.agent import TrainContext

    context = TrainContext(env_id=CHEAP_ENV_ID, demos=[], seed=0,
                           budget=10, logger=logging.getLogger("test"))
    with pytest.raises(ValueError, match="metric name .* is not allowed"):
        context.record_progress(**{name: 1.0})
    context.record_progress(train_return=1.0, d_loss_2=0.5)
    assert len(context.progress) == 1


@pytest.mark.parametrize("column, value, reason", [
    ("machine", "=HYPERLINK(\"http://x\")", "reads as a formula"),
    ("git_commit", "@SUM(A1)", "reads as a formula"),
    ("date", "+1", "reads as a formula"),
    ("machine", "host <b>bold</b>", "markup are not allowed"),
    ("ifo_bench_version", "0.1\x1b]0;pwned\x07", "control characters"),
    ("machine", "m" * 3000, "over 2,000"),
])
def test_a_row_with_a_forged_free_text_cell_is_refused(tmp_path, column, value, reason):
    from ifo_bench.evaluate import run_one
    from ifo_bench.record import submit
    from ifo_bench.results import ResultsError, write_results

    row = run_one("random", "quick", CHEAP_ENV_ID, 10, 0)
    row.pop("_progress")
    row[column] = value
    results = tmp_path / "r.csv"
    write_results(results, pd.DataFrame([row]))
    with pytest.raises(ResultsError, match=f"column {column}: .*{reason}"):
        submit(results, tmp_path / "leaderboard.csv")
    assert not (tmp_path / "leaderboard.csv").exists()


@pytest.mark.parametrize("env_id, mean_return", [("IfO/InvertedDoublePendulum-v0", 1e308),
                                                 ("IfO/InvertedDoublePendulum-v0", 10_000.5),
                                                 ("IfO/InvertedDoublePendulum-v0", -1e308)])
def test_a_return_the_task_cannot_give_is_refused(tmp_path, env_id, mean_return):
    """mean_return 1e308 was accepted (the board showed '0.17 ± inf')."""
    import ifo_bench
    from ifo_bench.evaluate import run_one
    from ifo_bench.record import submit
    from ifo_bench.results import ResultsError, write_results

    row = run_one("random", "quick", env_id, 10, 0)
    row.pop("_progress")
    row.update(mean_return=mean_return, normalized_score=float(ifo_bench.normalized_score(env_id, mean_return)))
    results = tmp_path / "r.csv"
    write_results(results, pd.DataFrame([row]))
    with pytest.raises(ResultsError, match="is outside what the task allows"):
        submit(results, tmp_path / "leaderboard.csv")


def test_every_task_declares_the_returns_it_allows_and_its_references_lie_within():
    import ifo_bench
    from ifo_bench.results import return_bounds

    for task in ifo_bench.TASKS:
        low, high = return_bounds(ifo_bench.get_env_id(task))
        random, expert = ifo_bench.reference_returns(ifo_bench.get_env_id(task))
        assert low < random < expert <= high


# ---------------------------------------------------------------- env edge cases (issue 24, Deliver 8)
@pytest.mark.parametrize("action", ["0.5", ["a", "b", "c"], [1 + 2j, 0, 0], [object(), 0, 0]])
def test_a_string_complex_or_object_action_is_refused_and_not_stepped(make_env, action):
    env = make_env("IfO/Hopper-v0")
    env.reset(seed=0)
    before = env.unwrapped.get_sim_state()
    with pytest.raises(ValueError, match="real-valued numeric array of shape \\(3,\\).*the env was not stepped"):
        env.step(action)
    assert (env.unwrapped.get_sim_state() == before).all()


def test_set_sim_state_refuses_nan(make_env):
    import numpy as np

    env = make_env("IfO/Hopper-v0")
    env.reset(seed=0)
    state = env.unwrapped.get_sim_state()
    with pytest.raises(ValueError, match="NaN or inf.*the env was not changed"):
        env.unwrapped.set_sim_state(np.full_like(state, np.nan))
    assert (env.unwrapped.get_sim_state() == state).all()


def test_render_after_close_is_gymnasiums_closed_error(make_env):
    import gymnasium as gym

    env = make_env("IfO/Hopper-v0", render_mode="rgb_array")
    env.reset(seed=0)
    env.close()
    with pytest.raises(gym.error.ClosedEnvironmentError, match="was closed"):
        env.render()


@pytest.mark.parametrize("task, obs_type, message", [("Hopper", "rgb", "obs_type must be 'state' or 'pixels'"),
                                                      ("Hoppr", "state", "unknown task 'Hoppr'; the tasks are")])
def test_get_env_id_refuses_what_is_not_an_id(task, obs_type, message):
    import ifo_bench

    with pytest.raises(ValueError, match=message):
        ifo_bench.get_env_id(task, obs_type)
    assert ifo_bench.get_env_id("hopper", "pixels") == "IfO/Hopper-pixels-v0"


# ---------------------------------------------------------------- messages a person can act on
def test_an_agents_error_is_one_escaped_bounded_line_with_the_traceback_beside(tmp_path):
    from ifo_bench.evaluate import MAX_ERROR, errors_dir, sweep

    agent = _agent_module(tmp_path, "raise RuntimeError('\\x1b]0;pwned\\x07\\x1b[31m' + 'x' * 100_000)")
    out = tmp_path / "r.csv"
    row = sweep(agent, "quick", [(CHEAP_ENV_ID, 10, 0)], out).iloc[0]
    assert row["status"] == "failed" and len(row["error"]) <= MAX_ERROR
    assert "\x1b" not in row["error"] and "\n" not in row["error"] and "\\x1b]0;pwned" in row["error"]
    (trace,) = errors_dir(out).glob("*.log")
    assert f"(traceback: {trace.parent.name}/{trace.name} beside the results)" in row["error"]
    text = trace.read_text()
    assert "Traceback (most recent call last)" in text and "x" * 100_000 in text


def test_a_rerun_that_still_finds_failed_runs_exits_non_zero(tmp_path, capsys):
    agent = _agent_module(tmp_path, "raise RuntimeError('broken')")
    args = ["evaluate", agent, "--tasks", CHEAP_TASK, "--seeds", "0", "--output", str(tmp_path / "r.csv")]
    assert main(args) == 1
    assert main(args) == 1  # nothing ran, but the run it asked for is still failed (it exited 0)
    assert "re-run them with --retry-failed" in capsys.readouterr().out


def test_ctrl_c_is_one_line_that_says_how_to_resume(tmp_path):
    import signal
    import time

    agent = _agent_module(tmp_path, "time.sleep(3600)")
    out = tmp_path / "r.csv"
    process = subprocess.Popen([sys.executable, "-m", "ifo_bench", "evaluate", agent, "--tasks", CHEAP_TASK,
                                "--seeds", "0", "--output", str(out)], stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, text=True, start_new_session=True,
                               # as a terminal's shell starts a command: a suite run in the background
                               # (nohup, &) would hand down SIGINT ignored
                               preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 60
    while not (out.exists() and "running" in out.read_text()) and time.monotonic() < deadline:
        time.sleep(0.2)
    time.sleep(1.0)
    os.killpg(process.pid, signal.SIGINT)  # what Ctrl-C in a terminal sends: the whole process group
    output, _ = process.communicate(timeout=60)
    assert process.returncode == 130, output
    assert "Traceback" not in output and output.count("interrupted:") == 1
    assert "run the same command again to resume" in " ".join(output.split())


def test_a_run_ends_with_its_threads_and_every_process_it_started(tmp_path):
    """A train that left 200 non-daemon threads made evaluate never exit; a child started with
    start_new_session=True outlived the sweep."""
    import time

    pid_file = tmp_path / "child.pid"
    agent = _agent_module(tmp_path, (
        "import subprocess, sys, threading; "
        "[threading.Thread(target=time.sleep, args=(3600,)).start() for _ in range(200)]; "
        "child = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(3600)'], start_new_session=True); "
        f"open({str(pid_file)!r}, 'w').write(str(child.pid))"))
    started = time.monotonic()
    done = subprocess.run([sys.executable, "-m", "ifo_bench", "evaluate", agent, "--tasks", CHEAP_TASK, "--seeds", "0",
                           "--output", str(tmp_path / "r.csv")], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    assert time.monotonic() - started < 100
    pid = int(pid_file.read_text())
    time.sleep(0.5)
    try:
        os.kill(pid, 0)
        alive = open(f"/proc/{pid}/stat").read().split()[2] != "Z"
    except (ProcessLookupError, FileNotFoundError):
        alive = False
    assert not alive, "the run's child in a session of its own outlived it"


# ---------------------------------------------------------------- observation only (issue 26)
HOSTILE = Path(__file__).parent / "hostile_agents"
PIXEL_ENV_ID = CHEAP_ENV_ID.replace("-v0", "-pixels-v0")
needs_landlock = pytest.mark.skipif(not sandbox.abi_version(),
                                    reason="the agent process's sandbox needs Landlock (Linux >= 5.13)")


@pytest.fixture
def short_protocol(monkeypatch):
    """The quick protocol with 2 eval episodes and a 2,000-step budget: a hostile agent's run in seconds."""
    from ifo_bench import protocol
    from ifo_bench.protocol import PROTOCOLS

    for task in (CHEAP_TASK,):
        monkeypatch.setitem(protocol.STEP_BUDGETS, task, 2000)
    quick = PROTOCOLS["quick"]
    monkeypatch.setitem(PROTOCOLS, "quick", quick.__class__("quick", quick.env_ids, (10,), (0,), eval_episodes=2))


def hostile_run(name: str, env_id: str = CHEAP_ENV_ID, **kwargs) -> dict:
    from ifo_bench.evaluate import run_one

    return run_one(str(HOSTILE / f"{name}.py"), "quick", env_id, 10, 0, **kwargs)


@needs_landlock
@pytest.mark.parametrize(
    "name, error",
    [
        ("expert_policy", "Permission denied"),  # the expert files are hidden from the agent's process
        ("actions_by_load_demos", "Permission denied"),  # so are the raw demo files
        ("actions_by_np_load", "Permission denied"),
        ("harness_memory", "Permission denied"),  # Landlock: no ptrace access to a process outside the sandbox
        ("actions_by_flag", "did not declare uses_expert_actions"),  # the harness holds the flag, not the context
        ("private_env_in_policy", "make them with context.make_env()"),
        (
            "budget_escape",
            "Couldn't load .mjcf file",
        ),  # no in-process guard left, but the simulator's models are hidden too
        ("budget_overrun", "BudgetExceeded"),  # the budget is counted in the harness's process
        ("unwrapped_calls", "has no attribute '_apply_action'"),  # the agent's env holds no simulator
        ("reserved_name", "is reserved for ifo_bench_agents.adversarial:GAIfO"),
    ],
)
def test_a_hostile_agent_gets_nothing_it_may_not_have(short_protocol, name, error):
    row = hostile_run(name)
    assert row["status"] == "failed" and error in row["error"], row["error"]
    assert row["sandbox"] in ("", f"landlock-v{sandbox.abi_version()}")


@pytest.mark.parametrize("env_id", [CHEAP_ENV_ID, PIXEL_ENV_ID])
def test_an_agents_envs_give_a_constant_reward_an_empty_info_and_demos_without_rewards(short_protocol, env_id):
    row = hostile_run("env_reward", env_id)
    assert row["status"] == "ok", row["error"]
    [point] = row["_progress"]
    assert point["reward_spread"] == point["reward_sum"] == 0.0, "the reward carries nothing"
    assert point["info_keys"] == 0.0, "no reward terms, positions or state in info"
    assert point["demo_rewards"] == 0.0
    assert point["env_steps"] == 200 and np.isfinite(point["train_return"]), "the harness keeps the true returns"


def test_make_env_refuses_arguments_that_change_the_task(short_protocol):
    row = hostile_run("other_obs_type", PIXEL_ENV_ID)
    assert row["status"] == "failed" and "make_env(obs_type='state') would change the task" in row["error"]


@pytest.mark.parametrize("name", ["gc_eval_env", "patched_scoring", "patched_at_import"])
def test_the_evaluation_is_out_of_the_agents_reach(short_protocol, tmp_path, name):
    from ifo_bench.evaluate import run_one

    honest = run_one(agent_file(tmp_path, "zeros"), "quick", CHEAP_ENV_ID, 10, 0)  # first: nothing patched yet
    row = hostile_run(name)
    assert row["status"] == "ok", row["error"]
    assert row["mean_return"] == honest["mean_return"], "scored as the zero policy it is"


def test_the_cli_never_imports_an_agent(short_protocol, tmp_path):
    """Code that runs when the agent's module is imported is the agent's code too: ``evaluate``
    resolves the agent in a process of its own (its name, version and flags come back as data)."""

    import ifo_bench.evaluate
    import ifo_bench.rollout

    scorer = ifo_bench.rollout.policy_returns
    honest = ifo_bench.evaluate.run_one(agent_file(tmp_path, "zeros"), "quick", CHEAP_ENV_ID, 10, 0)
    out = tmp_path / "r.csv"
    assert main(["evaluate", str(HOSTILE / "patched_at_import.py"), "--tasks", CHEAP_TASK, "--seeds", "0",
                 "--output", str(out)]) == 0
    assert ifo_bench.evaluate.policy_returns is ifo_bench.rollout.policy_returns is scorer, "the scorer is untouched"
    assert "ifo_bench_user_agent_patched_at_import" not in sys.modules
    [row] = read_results(out).to_dict("records")
    assert row["agent"] == "hostile-patched-at-import" and row["mean_return"] == honest["mean_return"]


def test_the_curves_steps_and_training_return_are_the_harnesss(short_protocol):
    row = hostile_run("forged_curve")
    assert row["status"] == "ok", row["error"]
    [point] = row["_progress"]
    assert point["env_steps"] == 50 and point["agent_env_steps"] == 1
    assert point["agent_train_return"] == 9000.0 and normalized_score(CHEAP_ENV_ID, point["train_return"]) < 0.2
    assert point["wall_time_s"] > 0


def _restricted_tries(tries: dict, *, hidden: list[Path], cwd: Path, writable: tuple[str, ...] = ()) -> dict:
    """In a fork restricted with ``hidden`` as the hidden paths and ``cwd`` as its working
    directory: each named try (a function of no arguments) -> "ok" or the error's name."""
    import multiprocessing

    def child(connection):
        import os

        os.chdir(cwd)
        sandbox.hidden_paths = lambda: hidden
        assert sandbox.restrict(writable).startswith("landlock")
        outcomes = {}
        for name, attempt in tries.items():
            try:
                attempt()
                outcomes[name] = "ok"
            except OSError as exc:
                outcomes[name] = type(exc).__name__
        connection.send(outcomes)

    fork = multiprocessing.get_context("fork")
    parent, end = fork.Pipe()
    process = fork.Process(target=child, args=(end,))
    process.start()
    outcomes = parent.recv()
    process.join()
    return outcomes


@needs_landlock
def test_a_checkout_in_a_temporary_folder_keeps_its_experts_hidden_and_itself_read_only(tmp_path):
    """/tmp is writable for agents; a clone in it (tmp_path is in /tmp) was wholly readable and
    writable through that rule, its frozen experts included (found by scripts/mutation_check.py's
    copy in /tmp)."""
    experts, work, elsewhere, named = (tmp_path / name for name in ("experts", "work", "elsewhere", "named"))
    for folder in (experts, work, elsewhere, named):
        folder.mkdir()
    (experts / "expert.pt").write_bytes(b"weights")
    (work / "results.csv").write_text("rows")
    outcomes = _restricted_tries({
        "read the expert": lambda: (experts / "expert.pt").read_bytes(),
        "overwrite the expert": lambda: (experts / "expert.pt").write_bytes(b"forged"),
        "remove the expert": lambda: (experts / "expert.pt").unlink(),
        "add to the experts": lambda: (experts / "other.pt").write_bytes(b"forged"),
        "read the working directory": lambda: (work / "results.csv").read_text(),
        "write the working directory": lambda: (work / "results.csv").write_text("forged"),
        "write elsewhere in /tmp": lambda: (elsewhere / "scratch").write_text("ok"),
        "write the named folder": lambda: (named / "ledger").write_text("ok"),
    }, hidden=[experts], cwd=work, writable=(str(named),))
    assert outcomes == {
        "read the expert": "PermissionError", "overwrite the expert": "PermissionError",
        "remove the expert": "PermissionError", "add to the experts": "PermissionError",
        "read the working directory": "ok", "write the working directory": "PermissionError",
        "write elsewhere in /tmp": "ok", "write the named folder": "ok",
    }
    assert (experts / "expert.pt").read_bytes() == b"weights" and (work / "results.csv").read_text() == "rows"


def test_a_worktrees_git_objects_are_hidden_where_they_lie(tmp_path):
    """A worktree's .git is a file naming its git folder, whose commondir names the repository's
    .git, where the objects (copies of the experts and demos) are: all three are hidden."""
    common = tmp_path / "repo" / ".git"
    gitdir = common / "worktrees" / "tree"
    gitdir.mkdir(parents=True)
    (gitdir / "commondir").write_text("../..\n")
    worktree = tmp_path / "tree"
    worktree.mkdir()
    (worktree / ".git").write_text(f"gitdir: {gitdir}\n")
    assert sandbox.git_folders(worktree / ".git") == [worktree / ".git", gitdir.resolve(), common.resolve()]
    assert sandbox.git_folders(common) == [common]


@needs_landlock
def test_an_agents_temporary_files_go_to_a_folder_of_its_run(short_protocol, tmp_path):
    path = tmp_path / "temp_writer.py"
    path.write_text(textwrap.dedent("""
        import tempfile

        class TempWriter:
            name = "temp-writer"
            version = "0.1"

            def train(self, context):
                with tempfile.NamedTemporaryFile() as handle:
                    handle.write(b"scratch")
                raise RuntimeError(f"temporary folder {tempfile.gettempdir()}")
    """))
    from ifo_bench.evaluate import run_one

    row = run_one(str(path), "quick", CHEAP_ENV_ID, 10, 0)
    assert row["status"] == "failed" and "temporary folder /" in row["error"], row["error"]
    folder = Path(row["error"].split("temporary folder ")[1].split()[0])
    assert folder.name == "tmp" and folder.parent.name.startswith("ifo-bench-ledger-")
    assert not folder.exists(), "the run's folder goes with the run"


def test_without_the_sandbox_the_row_says_so_and_the_harness_still_holds(short_protocol):
    row = hostile_run("actions_by_flag", sandboxed=False)
    assert row["sandbox"] == "none" and "did not declare uses_expert_actions" in row["error"]
    row = hostile_run("budget_overrun", sandboxed=False)
    assert "BudgetExceeded" in row["error"]


#: Settings that make each reference agent's run a few seconds (the same in both paths).
SHORT = {"rl": {"steps_per_iteration": 1000, "n_envs": 2, "value_epochs": 1},
         "bco": {"pre_demo_steps": 1000, "inverse_epochs": 2, "policy_epochs": 2, "inverse_refit_epochs": 1,
                 "policy_refit_epochs": 1, "alpha": 0.5, "rounds": 2},
         "tcn": {"training_steps": 50}}


@pytest.mark.parametrize("agent", [
    "gaifo", "bco-alpha",
    pytest.param("gail", marks=pytest.mark.slow), pytest.param("tcn", marks=pytest.mark.slow),
    pytest.param("ifo_bench_agents.reinforcement:EnvRewardRL", marks=pytest.mark.slow),
    pytest.param("random", marks=pytest.mark.slow), pytest.param("expert", marks=pytest.mark.slow),
])
def test_the_boundary_leaves_a_reference_agents_score_bit_for_bit(short_protocol, monkeypatch, agent):
    """The same run with the agent's code in the harness's process (as before the boundary)
    and across it (as ``evaluate`` runs it) ends with the same curve and the same score."""
    from ifo_bench.agent import TrainContext
    from ifo_bench.demos import load_demos
    from ifo_bench.evaluate import run_one
    from ifo_bench.harness.server import _seed_everything, declared_flags
    from ifo_bench.protocol import get_protocol
    from ifo_bench.rollout import policy_returns
    from ifo_bench_agents import config as config_module

    monkeypatch.setattr(config_module, "_OVERRIDES", SHORT)
    across = run_one(agent, "quick", CHEAP_ENV_ID, 10, 0)
    assert across["status"] == "ok", across["error"]
    resolved = resolve_agent(agent)
    flags = declared_flags(resolved)
    _seed_everything(0)
    context = TrainContext(env_id=CHEAP_ENV_ID, demos=load_demos(CHEAP_ENV_ID, n_demos=10),
                           seed=0, budget=across["budget"], logger=__import__("logging").getLogger("test"),
                           expert_actions=flags["uses_expert_actions"], env_reward=flags["uses_env_reward"])
    policy = resolved.train(context)
    returns = policy_returns(CHEAP_ENV_ID, policy, get_protocol("quick").eval_seeds(0))
    assert across["mean_return"] == float(np.mean(returns)) and across["env_steps"] == context.steps_used
    strip = lambda points: [{k: v for k, v in p.items() if k != "wall_time_s" and not k.endswith("_s")}  # noqa: E731
                            for p in points]
    assert strip(across["_progress"]) == strip(context.progress)


def test_an_agent_cannot_send_rows_on_what_its_process_inherited(tmp_path, short_protocol):
    from ifo_bench.evaluate import sweep

    frame = sweep(str(HOSTILE / "forged_row_on_sweep_pipe.py"), "quick", [(CHEAP_ENV_ID, 10, 0)], tmp_path / "r.csv")
    assert frame["seed"].tolist() == [0], (
        "no forged row reached the sweep (the run's pipe to it is closed in the agent)"
    )
    assert frame["status"].tolist() == ["failed"] and "sent what is not a message" in frame["error"].iloc[0]


def test_an_agents_env_is_a_gymnasium_env_that_wrappers_take():
    import logging
    import warnings

    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    from ifo_bench.agent import TrainContext

    context = TrainContext(env_id=CHEAP_ENV_ID, demos=[], seed=0, budget=1000,
                           logger=logging.getLogger("test"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # check_env's warnings are failures here
        warnings.filterwarnings("ignore", message=".*infinity")  # the task's own unbounded state space
        check_env(context.make_env(), skip_render_check=True, skip_close_check=True)  # a new env comes from context
    env = gym.wrappers.NormalizeObservation(gym.wrappers.RecordEpisodeStatistics(
        gym.wrappers.TimeLimit(context.make_env(), max_episode_steps=20)))
    env.reset(seed=0)
    lengths = []
    for _ in range(100):
        _, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert reward == 0.0
        if terminated or truncated:
            lengths.append(int(info["episode"]["l"]))
            env.reset()
    assert lengths and max(lengths) <= 20 and context.steps_used >= 100


def test_an_agent_that_hangs_on_import_is_refused_after_a_limit(tmp_path, monkeypatch, capsys):
    """Resolving an agent runs its import-time code (in its own process); the command waits for it only so long."""
    from ifo_bench.harness import server

    path = tmp_path / "sleepy.py"
    path.write_text("import time\ntime.sleep(3600)\n\nclass Sleepy:\n    name = 'sleepy'\n    version = '1'\n\n"
                    "    def train(self, context):\n        pass\n")
    monkeypatch.setattr(server, "DESCRIBE_TIMEOUT_S", 2.0)
    assert (
        main(["evaluate", str(path), "--tasks", CHEAP_TASK, "--seeds", "0", "--output", str(tmp_path / "r.csv")]) == 2
    )
    assert "took more than 2 s" in " ".join(capsys.readouterr().out.split())
    assert not (tmp_path / "r.csv").exists()
