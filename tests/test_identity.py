"""A row's computation (version, code, settings) and the replay check that keeps a task's rows
through a code change that leaves its computation as it was (ifo_bench/identity.py, replay.py)."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from ifo_bench.identity import Identity, settings_sha256
from ifo_bench.replay import Replay, compare

ROOT = Path(__file__).resolve().parent.parent


def test_settings_hash_ignores_key_order_and_refuses_what_is_not_data():
    assert settings_sha256({"a": 1, "b": [1.5, "x"]}) == settings_sha256({"b": [1.5, "x"], "a": 1})
    assert settings_sha256({"a": 1}) != settings_sha256({"a": 1.0001})
    with pytest.raises(ValueError, match="plain data"):
        settings_sha256({"a": object()})
    with pytest.raises(ValueError, match="plain data"):
        settings_sha256({"a": float("nan")})


def test_reference_agents_report_each_tasks_settings_apart_from_their_code():
    from ifo_bench.envs.registration import ALL_ENV_IDS
    from ifo_bench.harness.server import describe_agent
    from ifo_bench.snapshot import code_sha256_of

    gaifo, ppo = describe_agent("gaifo"), describe_agent("gaifo-ppo")
    assert set(gaifo.settings_sha256) == set(ALL_ENV_IDS)  # a retired id's too: its rows are still read
    from ifo_bench_agents.adversarial import GAIfO

    for env_id in ALL_ENV_IDS:  # the hash of what the agent's process reported, each task's own
        assert gaifo.settings_sha256[env_id] == settings_sha256(GAIfO().settings(env_id))
    assert ppo.settings_sha256["IfO/Hopper-v0"] != gaifo.settings_sha256["IfO/Hopper-v0"]  # the variant's options
    # the code hash is the package's .py files: the configs are the settings
    assert gaifo.code_sha256 == code_sha256_of("ifo_bench_agents.adversarial", ROOT / "agents" / "adversarial.py",
                                               with_data=False)
    assert gaifo.code_sha256 != code_sha256_of("ifo_bench_agents.adversarial", ROOT / "agents" / "adversarial.py")


def test_one_tasks_settings_change_leaves_the_others(tmp_path, monkeypatch):
    from ifo_bench_agents import config
    from ifo_bench_agents.adversarial import GAIfO

    before = {e: GAIfO().settings(e) for e in ("IfO/Hopper-v0", "IfO/Walker2D-v0", "IfO/Hopper-pixels-v0")}
    shutil.copytree(config.CONFIG_DIR, tmp_path / "configs")
    hopper = tmp_path / "configs" / "Hopper.toml"
    hopper.write_text(hopper.read_text().replace("max_kl = 0.03", "max_kl = 0.02", 1))
    monkeypatch.setattr(config, "CONFIG_DIR", tmp_path / "configs")
    after = {e: GAIfO().settings(e) for e in before}
    assert after["IfO/Walker2D-v0"] == before["IfO/Walker2D-v0"]
    for env_id in ("IfO/Hopper-v0", "IfO/Hopper-pixels-v0"):
        assert settings_sha256(after[env_id]) != settings_sha256(before[env_id])
        assert after[env_id]["rl"]["max_kl"] == 0.02


def test_a_row_records_the_settings_its_agent_reports(tmp_path):
    from ifo_bench.cli import main
    from ifo_bench.results import read_results

    agent = tmp_path / "tuned.py"
    agent.write_text(
        "import numpy as np\n\n"
        "class Tuned:\n    name = 'tuned'\n    version = '0.1'\n\n"
        "    def settings(self, env_id):\n        return {'gain': 0.5, 'task': env_id}\n\n"
        "    def train(self, context):\n        return lambda obs: np.zeros(1, np.float32)\n")
    out = tmp_path / "r.csv"
    assert main(["evaluate", str(agent), "--tasks", "InvertedDoublePendulum", "--seeds", "0", "--output",
                 str(out)]) == 0
    row = read_results(out).iloc[0]
    assert row["settings_sha256"] == settings_sha256({"gain": 0.5, "task": "IfO/InvertedDoublePendulum-v0"})
    # the code hash of a one-file agent is its file, whether or not it reports settings
    assert row["code_sha256"] and row["status"] == "ok"


def _replay(mean="1.25", steps=2048, settings="s", data="d", status="ok", code="c", earlier=""):
    return Replay("mine", Identity("1.0", code, settings), data, status, mean, steps, "" if status == "ok" else "boom",
                  "abc", earlier)


def test_the_replay_comparison_links_only_a_bit_identical_run_of_the_same_settings():
    assert compare(_replay(code="a"), _replay(code="b"))[0]
    same, why = compare(_replay(mean="1.25"), _replay(mean="1.2500000000000002"))
    assert not same and "the replays differ" in why
    assert not compare(_replay(), _replay(steps=2000))[0]
    same, why = compare(_replay(settings="s"), _replay(settings="t"))
    assert not same and "settings changed" in why
    # an earlier commit without settings hashes: the data files decide
    assert compare(_replay(settings=""), _replay(settings="t"))[0]
    same, why = compare(_replay(settings="", data="d"), _replay(settings="t", data="e"))
    assert not same and "data files" in why
    # ... unless this code reads the task's settings from the earlier commit's files: then they decide
    assert compare(_replay(settings="", data="d"), _replay(settings="t", data="e", earlier="t"))[0]
    same, why = compare(_replay(settings="", data="d"), _replay(settings="t", data="d", earlier="u"))
    assert not same and "earlier commit's config files" in why
    same, why = compare(_replay(status="failed"), _replay())
    assert not same and "boom" in why


@pytest.mark.slow
def test_replay_check_links_a_code_change_that_leaves_the_computation(tmp_path):
    """A clone with one commit that changes a comment of the reference agents' code: the code
    hash changes, the replay does not, and the link lets the old rows stand for the new code."""
    from ifo_bench.identity import Computations, equivalences_path, read_equivalences
    from ifo_bench.replay import replay_check

    clone = tmp_path / "clone"
    subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True)
    before = subprocess.run(["git", "-C", str(clone), "rev-parse", "HEAD"], capture_output=True, text=True,
                            check=True).stdout.strip()
    source = clone / "agents" / "adversarial.py"
    source.write_text(source.read_text() + "\n# a comment: no change to any computation\n")
    board = tmp_path / "board" / "leaderboard.csv"
    env_id = "IfO/InvertedDoublePendulum-v0"
    (verdict,) = replay_check("gaifo", [env_id], before, clone, board)
    assert verdict.same and verdict.linked, verdict.why
    assert verdict.before.identity.code != verdict.after.identity.code
    links = read_equivalences(equivalences_path(board))
    assert len(links) == 1 and links.iloc[0]["replay_return"] == verdict.after.mean_return
    assert Computations(links).same("gaifo", env_id, verdict.before.identity, verdict.after.identity)
    # a change to what is computed links nothing
    policy = clone / "agents" / "policy_optimization.py"
    policy.write_text(policy.read_text().replace("torch.manual_seed(context.seed)  # network initialization",
                                                 "torch.manual_seed(context.seed + 7)  # network initialization", 1))
    (changed,) = replay_check("gaifo", [env_id], before, clone, board)
    assert not changed.same and "differ" in changed.why
    assert len(read_equivalences(equivalences_path(board))) == 1
    # with a tuning run's --set options, both sides replay with them and the link is that label's identity
    policy.write_text(policy.read_text().replace("torch.manual_seed(context.seed + 7)",
                                                 "torch.manual_seed(context.seed)"))
    (tuned,) = replay_check("gaifo", [env_id], before, clone, board, settings=["rl.max_kl=0.02"])
    assert tuned.same and tuned.linked, tuned.why
    from ifo_bench_agents.adversarial import GAIfO
    from ifo_bench_agents.config import overridden

    with overridden({"rl": {"max_kl": 0.02}}):
        assert tuned.after.identity.settings == settings_sha256(GAIfO().settings(env_id))
    assert tuned.after.identity.settings != verdict.after.identity.settings
    assert tuned.after.mean_return != verdict.after.mean_return  # the option reached the replay's computation
    links = read_equivalences(equivalences_path(board))
    assert len(links) == 2 and links.iloc[1]["command"].endswith("--set rl.max_kl=0.02")


def test_replay_check_refuses_a_malformed_option_before_replaying(capsys):
    from ifo_bench.cli import main

    assert main(["replay-check", "gaifo", "--tasks", "Hopper", "--against", "HEAD", "--dry-run",
                 "--set", "max_kl=0.02"]) == 2
    assert "--set takes SECTION.KEY=VALUE, not 'max_kl=0.02'" in " ".join(capsys.readouterr().out.split())


def test_replay_check_names_a_commit_it_cannot_check_out(capsys):
    from ifo_bench.cli import main

    assert main(["replay-check", "gaifo", "--tasks", "InvertedDoublePendulum", "--against", "no-such-commit",
                 "--dry-run"]) == 2
    assert "cannot check out no-such-commit" in " ".join(capsys.readouterr().out.split())
