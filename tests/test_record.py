"""Nothing lost: the record under concurrent submits, killed writers and symlinks, and
evaluate kept out of the leaderboard's folder."""

from __future__ import annotations

import multiprocessing
import os

import pandas as pd
import pytest

from ifo_bench.cli import main
from ifo_bench.record import submit
from ifo_bench.results import read_results, write_results
from shipped import CHEAP_ENV_ID as TASK
from shipped import sealed

FORK = multiprocessing.get_context("fork")


@pytest.fixture(scope="module")
def random_rows() -> pd.DataFrame:
    """Real rows of the random baseline on the cheapest task, seeds 0-2."""
    from ifo_bench.evaluate import run_one

    return pd.DataFrame([run_one("random", "quick", TASK, 10, seed) for seed in (0, 1, 2)])


def _file_of(rows: pd.DataFrame, path, agent: str):
    write_results(path, sealed(rows.assign(agent=agent), path))
    return path


def _submit_quietly(results, board) -> None:
    submit(results, board)


def test_concurrent_submits_all_land(tmp_path, random_rows):
    """Ten submits at once of three rows each: every row is on the record (without the lock
    the board kept 9 of 30)."""
    board = tmp_path / "board" / "leaderboard.csv"
    board.parent.mkdir()
    files = [_file_of(random_rows, tmp_path / f"r{i}.csv", f"agent-{i}") for i in range(10)]
    processes = [FORK.Process(target=_submit_quietly, args=(f, board)) for f in files]
    for process in processes:
        process.start()
    for process in processes:
        process.join(timeout=120)
        assert process.exitcode == 0
    record = read_results(board, strict=True)
    assert len(record) == 30 and sorted(record["agent"].unique()) == sorted(f"agent-{i}" for i in range(10))


def test_a_killed_writers_temp_file_is_removed_by_the_next_submit(tmp_path, random_rows):
    board = tmp_path / "leaderboard.csv"
    leftover = tmp_path / "leaderboard.csv.k1ll3d.tmp"
    leftover.write_bytes(b"x" * 1000)  # what a writer SIGKILLed mid-write leaves
    submit(_file_of(random_rows, tmp_path / "r.csv", "mine"), board)
    assert not leftover.exists() and len(read_results(board)) == 3


def test_a_symlinked_record_is_followed_not_replaced(tmp_path, random_rows):
    real = tmp_path / "elsewhere" / "leaderboard.csv"
    real.parent.mkdir()
    link = tmp_path / "leaderboard.csv"
    link.symlink_to(real)
    submit(_file_of(random_rows, tmp_path / "r.csv", "mine"), link)
    assert link.is_symlink() and os.readlink(link) == str(real)
    assert len(read_results(real)) == 3


def test_a_symlinked_results_file_is_followed_by_evaluate(tmp_path):
    from ifo_bench.evaluate import sweep

    real = tmp_path / "store" / "r.csv"
    real.parent.mkdir()
    link = tmp_path / "r.csv"
    link.symlink_to(real)
    sweep("random", "quick", [(TASK, 10, 0)], link)
    assert link.is_symlink() and len(read_results(real)) == 1


@pytest.mark.parametrize("output", ["leaderboard/leaderboard.csv", "leaderboard/anything.csv",
                                    "elsewhere/diagnostics.csv"])
def test_evaluate_refuses_to_write_into_the_record(tmp_path, monkeypatch, capsys, output):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "leaderboard").mkdir()
    assert main(["evaluate", "random", "--tasks", "InvertedDoublePendulum", "--seeds", "0", "--output", output]) == 2
    message = " ".join(capsys.readouterr().out.split())
    assert "rows reach the board only through ifo-bench submit" in message
    assert not (tmp_path / output).exists()


def test_evaluate_refuses_the_leaderboard_folder_from_a_folder_below_the_checkout(tmp_path, monkeypatch, capsys):
    """The leaderboard's folder was found relative to the working directory only: from a subfolder,
    ``--output ../leaderboard/x.csv`` went through."""
    (tmp_path / "pyproject.toml").write_text("")
    (tmp_path / "leaderboard").mkdir()
    (tmp_path / "leaderboard" / "leaderboard.csv").write_text("")
    (tmp_path / "work").mkdir()
    monkeypatch.chdir(tmp_path / "work")
    assert main(["evaluate", "random", "--tasks", "InvertedDoublePendulum", "--seeds", "0",
                 "--output", "../leaderboard/x.csv"]) == 2
    assert "is in the leaderboard folder" in " ".join(capsys.readouterr().out.split())
    assert not (tmp_path / "leaderboard" / "x.csv").exists()


def test_evaluate_refuses_a_folder_as_output(tmp_path, capsys):
    assert (
        main(["evaluate", "random", "--tasks", "InvertedDoublePendulum", "--seeds", "0", "--output", str(tmp_path)])
        == 2
    )
    assert "is a folder; give a results CSV" in " ".join(capsys.readouterr().out.split())


# ---------------------------------------------------------------- one computation per agent and task
OTHER_TASK = "IfO/InvertedPendulumSwingup-v0"


def _on(rows: pd.DataFrame, env_id: str) -> pd.DataFrame:
    """The rows as if run on ``env_id`` (their digests are sealed again by ``_file_of``)."""
    from ifo_bench.envs.registration import task_of
    from ifo_bench.protocol import get_protocol
    from ifo_bench.scoring import normalized_score

    return rows.assign(env_id=env_id, task=task_of(env_id), budget=get_protocol("quick").budget(env_id),
                       normalized_score=[normalized_score(env_id, float(r)) for r in rows["mean_return"]])


def _two_tasks(rows: pd.DataFrame) -> pd.DataFrame:
    return pd.concat([rows, _on(rows, OTHER_TASK)], ignore_index=True)


def test_a_new_version_is_refused_until_its_task_is_archived(tmp_path, random_rows):
    from ifo_bench.results import ResultsError

    board = tmp_path / "leaderboard.csv"
    submit(_file_of(_two_tasks(random_rows.assign(agent_version="0.1")), tmp_path / "old.csv", "mine"), board)
    newer = _file_of(random_rows.assign(agent_version="0.2"), tmp_path / "new.csv", "mine")
    with pytest.raises(ResultsError, match=rf"mine on {TASK} are another computation than the record's 3 rows "
                                           r"\(other version: version 0.2.*--archive-old"):
        submit(newer, board)
    said = []
    assert submit(newer, board, archive_old=True, on_archive=said.append) == (3, 0)
    record, archive = read_results(board), read_results(tmp_path / "archive" / "leaderboard.csv")
    # the task re-run moved its own rows only: the other task keeps version 0.1's
    assert set(record.loc[record["env_id"] == TASK, "agent_version"]) == {"0.2"}
    assert set(record.loc[record["env_id"] == OTHER_TASK, "agent_version"]) == {"0.1"}
    assert set(archive["agent_version"]) == {"0.1"} and set(archive["env_id"]) == {TASK}
    assert len(said) == 1 and f"moved mine 0.1 on {TASK} (3 rows)" in said[0]


def test_a_submission_of_two_computations_of_a_task_is_refused(tmp_path, random_rows):
    from ifo_bench.results import ResultsError

    mixed = pd.concat([random_rows.assign(agent_version="0.1"), random_rows.assign(agent_version="0.2")])
    with pytest.raises(ResultsError, match=f"holds rows of mine on {TASK} from two computations"):
        submit(_file_of(mixed, tmp_path / "mixed.csv", "mine"), tmp_path / "leaderboard.csv")
    # two versions on two tasks are two tasks' computations: accepted
    apart = pd.concat([random_rows.assign(agent_version="0.1"), _on(random_rows, OTHER_TASK).assign(
        agent_version="0.2")])
    assert submit(_file_of(apart, tmp_path / "apart.csv", "mine"), tmp_path / "leaderboard.csv") == (6, 0)


def test_changed_code_under_the_same_version_is_refused(tmp_path, random_rows):
    from ifo_bench.results import ResultsError

    board = tmp_path / "leaderboard.csv"
    first = random_rows.iloc[:2].assign(code_sha256="e" * 64)
    submit(_file_of(first, tmp_path / "a.csv", "mine"), board)
    changed = random_rows.iloc[2:].assign(code_sha256="f" * 64)
    with pytest.raises(ResultsError, match=r"another computation .* \(other code: .*code ffffffffffff.*"
                                           r"the record's: .*code eeeeeeeeeeee.*replay-check mine"):
        submit(_file_of(changed, tmp_path / "b.csv", "mine"), board)


def test_a_settings_change_re_runs_its_task_only(tmp_path, random_rows):
    """Rows record their task's settings hash: new settings on one task make that task's
    rows another computation, and leave the other task's rows standing."""
    from ifo_bench.results import ResultsError

    board = tmp_path / "leaderboard.csv"
    code = "c" * 64
    old = _two_tasks(random_rows.iloc[:2]).assign(code_sha256=code, settings_sha256="1" * 64)
    submit(_file_of(old, tmp_path / "old.csv", "mine"), board)
    other_unchanged = _on(random_rows.iloc[2:], OTHER_TASK).assign(code_sha256=code, settings_sha256="1" * 64)
    retuned = random_rows.iloc[2:].assign(code_sha256=code, settings_sha256="2" * 64)
    assert submit(_file_of(other_unchanged, tmp_path / "same.csv", "mine"), board) == (1, 0)
    with pytest.raises(ResultsError, match=r"other settings: .*settings 222222222222"):
        submit(_file_of(retuned, tmp_path / "new.csv", "mine"), board)
    assert submit(_file_of(retuned, tmp_path / "new.csv", "mine"), board, archive_old=True) == (1, 0)
    record = read_results(board)
    assert set(record.loc[record["env_id"] == TASK, "settings_sha256"]) == {"2" * 64}
    assert (record["env_id"] == OTHER_TASK).sum() == 3


def test_archive_old_retires_rows_without_an_identity_that_the_new_rows_re_ran_to_another_result(tmp_path,
                                                                                                   random_rows):
    """Rows from before identities were recorded pass for any computation of their version;
    a submission that re-runs one of their runs to another return supersedes them, when asked."""
    from ifo_bench.results import ResultsError

    board = tmp_path / "leaderboard.csv"
    legacy = random_rows.iloc[:2].assign(code_sha256="", settings_sha256="")  # seeds 0 and 1
    submit(_file_of(legacy, tmp_path / "old.csv", "mine"), board)
    more_seeds = random_rows.iloc[2:].assign(code_sha256="c" * 64, settings_sha256="2" * 64)  # seed 2
    rerun = random_rows.iloc[:1].assign(code_sha256="c" * 64, settings_sha256="2" * 64,  # seed 0 again
                                        mean_return=random_rows["mean_return"].iloc[:1] + 1.0)
    rerun = rerun.assign(normalized_score=_on(rerun, TASK)["normalized_score"])
    # without a clash the legacy rows stand, even with --archive-old: nothing shows them another computation
    assert submit(_file_of(more_seeds, tmp_path / "more.csv", "mine"), board, archive_old=True) == (1, 0)
    assert len(read_results(board)) == 3
    with pytest.raises(ResultsError, match=r"this run is on the leaderboard with another result \(mean return "
                                           r".* there, .* here\).*submit them with --archive-old"):
        submit(_file_of(rerun, tmp_path / "rerun.csv", "mine"), board)
    said = []
    assert submit(_file_of(rerun, tmp_path / "rerun.csv", "mine"), board, archive_old=True,
                  on_archive=said.append) == (1, 0)
    record, archive = read_results(board), read_results(tmp_path / "archive" / "leaderboard.csv")
    assert len(archive) == 2 and set(archive["code_sha256"]) == {""}  # both legacy rows, not only the re-run one
    assert sorted(record["seed"]) == [0, 2] and set(record["code_sha256"]) == {"c" * 64}
    assert len(said) == 1 and "(2 rows)" in said[0]


def test_an_equivalence_keeps_a_task_rows_under_new_code(tmp_path, random_rows):
    """A code change that a replay showed to leave the task's computation as it was
    (equivalences.csv) is the same computation: new rows of the task join the old ones."""
    from ifo_bench.identity import add_equivalence, equivalences_path
    from ifo_bench.results import ResultsError

    board = tmp_path / "leaderboard.csv"
    submit(_file_of(random_rows.iloc[:2].assign(code_sha256="a" * 64), tmp_path / "old.csv", "mine"), board)
    new_code = random_rows.iloc[2:].assign(code_sha256="b" * 64)
    on_other = _on(random_rows.iloc[:2], OTHER_TASK).assign(code_sha256="a" * 64)
    submit(_file_of(on_other, tmp_path / "other.csv", "mine"), board)
    link = {"agent": "mine", "env_id": TASK, "from_version": "1.0", "from_code_sha256": "a" * 64,
            "from_settings_sha256": "", "to_version": "1.0", "to_code_sha256": "b" * 64, "to_settings_sha256": "",
            "replay_return": "1.5", "replay_env_steps": "2000", "from_commit": "abc", "to_commit": "def",
            "machine": "test", "date": "2026-12-17", "command": "ifo-bench replay-check mine"}
    assert add_equivalence(equivalences_path(board), link) is True
    assert add_equivalence(equivalences_path(board), link) is False  # the same link once
    assert submit(_file_of(new_code, tmp_path / "new.csv", "mine"), board) == (1, 0)
    # the link is of that task only: the other task's rows are still another computation for the new code
    with pytest.raises(ResultsError, match="another computation"):
        submit(_file_of(_on(random_rows.iloc[2:], OTHER_TASK).assign(code_sha256="b" * 64), tmp_path / "o.csv",
                        "mine"), board)


def test_rows_from_before_hashes_count_as_their_version(tmp_path, random_rows):
    board = tmp_path / "leaderboard.csv"
    submit(_file_of(random_rows.iloc[:2].assign(code_sha256="", settings_sha256=""), tmp_path / "a.csv", "mine"),
           board)
    assert submit(_file_of(random_rows.iloc[2:].assign(code_sha256="d" * 64), tmp_path / "b.csv", "mine"),
                  board) == (1, 0)


def test_the_board_says_which_computation_each_task_holds(tmp_path, random_rows):
    from ifo_bench.identity import identity_table

    board = _two_tasks(random_rows).assign(agent="mine", code_sha256="a" * 64)
    board.loc[board["env_id"] == OTHER_TASK, "agent_version"] = "0.9"
    table = identity_table(board, pd.DataFrame(columns=["agent", "env_id", "to_version", "to_code_sha256",
                                                        "to_settings_sha256", "from_version", "from_code_sha256",
                                                        "from_settings_sha256"]))
    assert list(table["env_id"]) == sorted([TASK, OTHER_TASK])
    assert set(table["rows"]) == {3} and set(table["code_sha256"]) == {"a" * 12}
    assert dict(zip(table["env_id"], table["version"], strict=True))[OTHER_TASK] == "0.9"


def test_tables_never_average_versions(random_rows):
    from ifo_bench.aggregate import across_tasks, per_task

    mixed = pd.concat([random_rows.assign(agent_version="0.1"), random_rows.assign(agent_version="0.2")])
    for table in (per_task, across_tasks):
        with pytest.raises(ValueError, match="versions 0.1, 0.2 of random on .* never averaged"):
            table(mixed)
    # one version per task: an agent's tasks may hold different versions
    apart = pd.concat([random_rows.assign(agent_version="0.1"), _on(random_rows, OTHER_TASK).assign(
        agent_version="0.2")])
    assert set(per_task(apart)["seeds"]) == {3}


AGENT = '''
import numpy as np

class Mine:
    name = "mine"
    version = "{version}"

    def train(self, context):
        return lambda obs: np.zeros(1, np.float32)  # {comment}
'''


def test_evaluate_shows_one_version_and_refuses_changed_code(tmp_path, capsys):
    path, out = tmp_path / "mine.py", tmp_path / "r.csv"
    args = ["evaluate", str(path), "--tasks", "InvertedDoublePendulum", "--output", str(out)]
    path.write_text(AGENT.format(version="0.1", comment="first"))
    assert main([*args, "--seeds", "0", "1"]) == 0
    path.write_text(AGENT.format(version="0.2", comment="second"))
    capsys.readouterr()
    assert main([*args, "--seeds", "0"]) == 0
    import re

    seeds = re.search(r"InvertedDoublePendulum\s*│\s*state\s*│\s*10\s*│[^│]*│\s*(\d+)\s*│", capsys.readouterr().out)
    assert seeds and seeds.group(1) == "1", "0.2's one seed, not averaged with 0.1's two"
    path.write_text(AGENT.format(version="0.2", comment="edited without a new version"))
    assert main([*args, "--seeds", "1"]) == 2
    message = " ".join(capsys.readouterr().out.split())
    assert "made with other code" in message and "bump the agent's version" in message
    assert len(read_results(out)) == 3
    # runs that are all in already add nothing, so they mix nothing: the command says so and succeeds
    assert main([*args, "--seeds", "0"]) == 0
    message = " ".join(capsys.readouterr().out.split())
    assert "1 already in" in message and "0 to run" in message
    assert "nothing to run; note that" in message and "made with other code" in message
    assert len(read_results(out)) == 3


def test_a_dead_claim_of_other_code_holds_no_result_and_does_not_block_the_run(tmp_path, capsys):
    """A run killed at a code change leaves its claim row with the old identity: the run starts
    again under the new code. A live claim of other code (a worker at another commit running it
    now) is left to its worker, and the command says that the file holds another computation."""
    import platform
    import subprocess
    import sys

    from ifo_bench.results import write_results

    path, out = tmp_path / "mine.py", tmp_path / "r.csv"
    args = ["evaluate", str(path), "--tasks", "InvertedDoublePendulum", "--seeds", "0", "--output", str(out)]
    path.write_text(AGENT.format(version="0.1", comment="first"))
    assert main(args) == 0
    finished = read_results(out)
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    for pid, live in ((gone.pid, False), (os.getpid(), True)):
        claim = finished.assign(status="running", error=f"claimed by pid {pid} on {platform.node()}")
        write_results(out, claim)
        path.write_text(AGENT.format(version="0.1", comment=f"edited, claim of pid {pid}"))
        capsys.readouterr()
        assert main(args) == 0
        rows, message = read_results(out), " ".join(capsys.readouterr().out.split())
        if live:
            assert list(rows["status"]) == ["running"] and rows["error"].iloc[0] == claim["error"].iloc[0]
            assert "0 to run" in message and "made with other code" in message
        else:
            assert list(rows["status"]) == ["ok"] and rows["code_sha256"].iloc[0] != finished["code_sha256"].iloc[0]
            assert "made with other code" not in message


def test_evaluate_adds_to_rows_that_the_records_equivalence_links_to_the_code_of_now(tmp_path, capsys,
                                                                                      monkeypatch):
    """A code change that ifo-bench replay-check showed to leave the task's computation as it
    was (a link in the checkout's equivalences.csv) lets new runs join the old rows."""
    from ifo_bench.identity import EQUIVALENCE_COLUMNS, equivalences_path
    from ifo_bench.snapshot import code_sha256_of

    path, out = tmp_path / "mine.py", tmp_path / "r.csv"
    args = ["evaluate", str(path), "--tasks", "InvertedDoublePendulum", "--output", str(out)]
    path.write_text(AGENT.format(version="0.1", comment="first"))
    assert main([*args, "--seeds", "0"]) == 0
    before = read_results(out).iloc[0]
    path.write_text(AGENT.format(version="0.1", comment="a comment changed"))
    checkout = tmp_path / "checkout"  # a checkout whose record links the two hashes for this task alone
    (checkout / "leaderboard").mkdir(parents=True)
    (checkout / "pyproject.toml").write_text("")
    (checkout / "leaderboard" / "leaderboard.csv").write_text("")
    link = dict.fromkeys(EQUIVALENCE_COLUMNS, "")
    link.update(agent="mine", env_id=before["env_id"], from_version="0.1", from_code_sha256=before["code_sha256"],
                to_version="0.1", to_code_sha256=code_sha256_of("mine", path))
    pd.DataFrame([link]).to_csv(equivalences_path(checkout / "leaderboard" / "leaderboard.csv"), index=False)
    monkeypatch.chdir(tmp_path)
    assert main([*args, "--seeds", "1"]) == 2  # outside that checkout: refused, with the way out
    assert "ifo-bench replay-check mine --tasks InvertedDoublePendulum" in " ".join(capsys.readouterr().out.split())
    monkeypatch.chdir(checkout)
    assert main([*args, "--seeds", "1"]) == 0
    rows = read_results(out)
    assert sorted(rows["seed"]) == [0, 1] and rows["code_sha256"].nunique() == 2


def test_evaluates_summary_says_when_the_boards_cell_ran_with_other_settings(tmp_path, monkeypatch, random_rows):
    """A fresh result beside the board's: the same version but other settings are two
    computations, and the summary's "on the leaderboard" cell says so."""
    from rich.console import Console

    from ifo_bench.cli_views import sweep_summary

    checkout = tmp_path / "checkout"
    (checkout / "leaderboard").mkdir(parents=True)
    (checkout / "pyproject.toml").write_text("")
    rows = random_rows.assign(agent="mine")
    submit(_file_of(rows.assign(settings_sha256="a" * 64), tmp_path / "a.csv", "mine"),
           checkout / "leaderboard" / "leaderboard.csv")
    monkeypatch.chdir(checkout)

    def cell(settings: str) -> str:
        console = Console(width=250, record=True)
        console.print(sweep_summary(rows.assign(settings_sha256=settings), "mine", str(rows["agent_version"][0]),
                                    "quick", tmp_path / "r.csv"))
        return console.export_text()

    assert "version 1.0)" in cell("a" * 64) and "other settings" not in cell("a" * 64)
    assert "version 1.0, other settings)" in cell("b" * 64)


def test_the_diagnostics_record_keeps_versions_side_by_side(tmp_path, random_rows):
    """Its table shows each version apart, so a new version of a diagnostic is added, not refused."""
    board = tmp_path / "leaderboard.csv"
    line = random_rows.assign(agent="rl-line", uses_env_reward=True)
    submit(_file_of(line.assign(agent_version="1.0"), tmp_path / "a.csv", "rl-line"), board, diagnostics=True)
    submit(_file_of(line.assign(agent_version="2.0"), tmp_path / "b.csv", "rl-line"), board, diagnostics=True)
    assert sorted(read_results(tmp_path / "diagnostics.csv")["agent_version"].unique()) == ["1.0", "2.0"]


def test_archive_old_in_the_diagnostics_record_replaces_a_re_run_versions_rows_only(tmp_path, random_rows):
    """A diagnostic re-run under new settings (same version, same seeds) replaces that
    version's rows on that task when asked (--archive-old once did nothing there and the
    refusal asked for the flag it had been given); other versions stay side by side."""
    from ifo_bench.results import ResultsError

    board = tmp_path / "leaderboard.csv"
    line = random_rows.assign(agent="rl-line", uses_env_reward=True, code_sha256="c" * 64)
    submit(_file_of(line.assign(agent_version="1.0", settings_sha256="0" * 64), tmp_path / "v1.csv", "rl-line"),
           board, diagnostics=True)
    submit(_file_of(line.assign(agent_version="2.0", settings_sha256="1" * 64), tmp_path / "old.csv", "rl-line"),
           board, diagnostics=True)
    from ifo_bench.scoring import normalized_score

    returns = line["mean_return"] + 1.0
    rerun = line.assign(agent_version="2.0", settings_sha256="2" * 64, mean_return=returns,
                        normalized_score=[normalized_score(e, r) for e, r in zip(line["env_id"], returns, strict=True)])
    with pytest.raises(ResultsError, match="with another result"):
        submit(_file_of(rerun, tmp_path / "new.csv", "rl-line"), board, diagnostics=True)
    lines = []
    assert submit(tmp_path / "new.csv", board, diagnostics=True, archive_old=True, on_archive=lines.append) == (3, 0)
    record = read_results(tmp_path / "diagnostics.csv")
    assert set(record.loc[record["agent_version"] == "2.0", "settings_sha256"]) == {"2" * 64}
    assert (record["agent_version"] == "1.0").sum() == 3, "another version's rows stay"
    archived = read_results(tmp_path / "archive" / "diagnostics.csv")
    assert set(archived["settings_sha256"]) == {"1" * 64} and len(archived) == 3
    assert lines and "rl-line 2.0" in lines[0]


def test_code_hashes_are_compared_per_version_when_the_record_holds_one_row(tmp_path, random_rows):
    from ifo_bench.results import ResultsError

    board = tmp_path / "leaderboard.csv"
    submit(_file_of(random_rows.iloc[:1].assign(code_sha256="a" * 64), tmp_path / "a.csv", "mine"), board)
    submit(_file_of(random_rows.iloc[1:2].assign(code_sha256="a" * 64), tmp_path / "b.csv", "mine"), board)
    with pytest.raises(ResultsError, match="another computation .* \\(other code: "):
        submit(_file_of(random_rows.iloc[2:].assign(code_sha256="b" * 64), tmp_path / "c.csv", "mine"), board)


@pytest.mark.filterwarnings("ignore:.*out of date")
def test_rows_of_a_retired_task_id_are_refused_and_the_record_is_left_alone(tmp_path, random_rows):
    from ifo_bench.results import ResultsError

    board = tmp_path / "leaderboard.csv"
    submit(_file_of(random_rows.iloc[:1], tmp_path / "a.csv", "mine"), board)
    before = board.read_bytes()
    old_view = _on(random_rows.iloc[1:], "IfO/InvertedDoublePendulum-pixels-v0").assign(obs_type="pixels")
    with pytest.raises(ResultsError, match="pixels-v0, a task id that IfO/InvertedDoublePendulum-pixels-v1 replaced "
                                           "\\(2 such rows\\).* nothing was submitted"):
        submit(_file_of(old_view, tmp_path / "b.csv", "mine"), board)
    assert board.read_bytes() == before


def test_a_row_from_a_dirty_tree_is_refused(tmp_path, random_rows):
    from ifo_bench.results import ResultsError

    dirty = random_rows.assign(git_commit="25d3a48ad12ff0c48df63904d265aff11289faa2-dirty")
    with pytest.raises(
        ResultsError, match="uncommitted changes to ifo_bench/ or agents/ .* commit them and run it again"
    ):
        submit(_file_of(dirty, tmp_path / "r.csv", "mine"), tmp_path / "leaderboard.csv")


# ---------------------------------------------------------------- rows as evaluate wrote them
CURVE_AGENT = '''
import numpy as np

class CurveAgent:
    name = "digest-agent"
    version = "1"

    def train(self, context):
        env = context.make_env()
        env.reset(seed=0)
        for step in range(1, 201):
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            if terminated or truncated:
                env.reset()
            if step % 100 == 0:
                context.record_progress(loss=1.0 / step)
        return lambda obs: np.zeros(context.action_space.shape, np.float32)
'''


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    """A results file and curve written by a sweep (the digest's only writer), and its rows."""
    from ifo_bench import protocol
    from ifo_bench.evaluate import sweep

    folder = tmp_path_factory.mktemp("swept")
    (folder / "agent.py").write_text(CURVE_AGENT)
    results = folder / "results" / "r.csv"
    with pytest.MonkeyPatch.context() as patch:
        patch.setitem(protocol.STEP_BUDGETS, TASK.split("/")[1].removesuffix("-v0"), 200)
        sweep(str(folder / "agent.py"), "quick", [(TASK, 10, 0), (TASK, 10, 1)], results)
    return results


@pytest.fixture
def short_budget(monkeypatch):
    """The budget the swept rows were made with, for the checks of their submission."""
    from ifo_bench import protocol

    monkeypatch.setitem(protocol.STEP_BUDGETS, TASK.split("/")[1].removesuffix("-v0"), 200)


def _copy_of(swept, tmp_path):
    """The swept results file and its curves, copied (each test changes its own)."""
    import shutil

    target = tmp_path / "results"
    shutil.copytree(swept.parent, target)
    return target / swept.name


def test_rows_as_evaluate_wrote_them_are_accepted_after_the_file_is_rewritten(swept, short_budget, tmp_path):
    from ifo_bench.results import append_row

    results = _copy_of(swept, tmp_path)
    frame = read_results(results)
    assert frame["run_digest"].str.fullmatch(r"sha256:[0-9a-f]{64}\+curve").all(), "each row's digest, with its curve"
    write_results(results, read_results(results))  # read and written again, as a results file is when rows are added
    append_row(results, {**frame.iloc[0].to_dict(), "seed": 9, "status": "running"})
    kept = tmp_path / "kept.csv"
    write_results(kept, read_results(results)[lambda f: f["status"] == "ok"])
    import shutil

    shutil.copytree(results.with_name("r.curves"), tmp_path / "kept.curves")
    board = tmp_path / "board" / "leaderboard.csv"
    assert submit(kept, board) == (2, 0)
    assert read_results(board, strict=True)["run_digest"].tolist() == frame["run_digest"].tolist()


@pytest.mark.parametrize("column, value", [("mean_return", None), ("uses_expert_actions", True), ("seed", 2),
                                           ("git_commit", "0" * 40), ("run_digest", "")])
def test_a_row_changed_after_evaluate_wrote_it_is_refused(swept, short_budget, tmp_path, column, value):
    from ifo_bench.results import ResultsError
    from ifo_bench.scoring import normalized_score

    results = _copy_of(swept, tmp_path)
    frame = read_results(results)
    if column == "mean_return":  # a better score, consistent with the references: only the digest tells
        frame.loc[0, "mean_return"] += 100.0
        frame.loc[0, "normalized_score"] = normalized_score(TASK, frame.loc[0, "mean_return"])
    else:
        frame.loc[0, column] = value
    if column == "seed":
        results.with_name("r.curves").joinpath(
            curve_name_of(frame.iloc[0].to_dict() | {"seed": 0})).rename(
            results.with_name("r.curves") / curve_name_of(frame.iloc[0].to_dict()))  # its curve goes with it
    write_results(results, frame)
    expected = "has no run_digest" if column == "run_digest" else "not as ifo-bench evaluate wrote it"
    with pytest.raises(ResultsError, match=f"row 2 .*{expected}"):
        submit(results, tmp_path / "leaderboard.csv")
    assert not (tmp_path / "leaderboard.csv").exists(), "nothing written"


def curve_name_of(row: dict) -> str:
    from ifo_bench.curves import curve_name

    return curve_name(row)


def test_a_curve_changed_or_lost_beside_its_row_is_refused(swept, short_budget, tmp_path):
    from ifo_bench.results import ResultsError

    results = _copy_of(swept, tmp_path)
    curve = results.with_name("r.curves") / curve_name_of(read_results(results).iloc[0].to_dict())
    curve.write_text(curve.read_text().replace("0.01", "0.02"))
    with pytest.raises(ResultsError, match="row 2 .*the row or its learning curve was changed"):
        submit(results, tmp_path / "leaderboard.csv")
    curve.unlink()
    with pytest.raises(ResultsError, match=f"row 2 .*learning curve {curve.name} is missing"):
        submit(results, tmp_path / "leaderboard.csv")


def test_a_row_made_before_digests_existed_is_accepted_without_one(swept, short_budget, tmp_path):
    """Rows of commits whose evaluate wrote no digest (the record's older rows, a campaign's
    runs at such a commit) are accepted as before; ``ifo-bench reproduce`` re-runs them."""
    import subprocess

    first = subprocess.run(
        ["git", "rev-list", "--max-parents=0", "HEAD"], capture_output=True, text=True
    ).stdout.split()
    if not first:
        pytest.skip("needs the checkout's git history")
    results = _copy_of(swept, tmp_path)
    frame = read_results(results).assign(run_digest="", git_commit=first[0])  # the first commit: no digests then
    write_results(results, frame)
    assert submit(results, tmp_path / "leaderboard.csv") == (2, 0)
