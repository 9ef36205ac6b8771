"""IQM and bootstrap CIs, the leaderboard outputs and submission validation."""

import numpy as np
import pandas as pd
import pytest

import ifo_bench
from ifo_bench.aggregate import iqm, per_task, stratified_bootstrap_ci, stratified_resamples
from ifo_bench.cli import main
from ifo_bench.record import submit
from ifo_bench.results import ResultsError, read_results, write_results
from shipped import CHEAP_ENV_ID as TASK
from shipped import sealed


def test_iqm_matches_definition():
    assert iqm(np.arange(8)) == pytest.approx(np.mean([2, 3, 4, 5]))
    assert iqm([5.0]) == 5.0
    rng = np.random.default_rng(0)
    x = rng.normal(size=40)
    assert iqm(x) == pytest.approx(np.sort(x)[10:30].mean())


def test_bootstrap_ci_contains_its_point_and_is_deterministic():
    rng = np.random.default_rng(1)
    by_task = [rng.normal(loc, 0.2, size=3) for loc in (0.2, 0.5, 0.9, 1.0)]
    point, low, high = stratified_bootstrap_ci(by_task)
    assert low <= point <= high and high - low > 0
    assert stratified_bootstrap_ci(by_task) == (point, low, high)
    same = [np.full(3, 0.7)] * 4
    assert stratified_bootstrap_ci(same) == pytest.approx((0.7, 0.7, 0.7))


def rows(agent="random", seeds=(0, 1, 2)):
    """Real result rows: the random baseline on the cheapest task."""
    from ifo_bench.evaluate import run_one

    return pd.DataFrame([run_one(agent, "quick", TASK, 10, s) for s in seeds])


@pytest.fixture(scope="module")
def results_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("results") / "results.csv"
    frame = pd.concat([rows("random"), rows("expert")], ignore_index=True)
    write_results(path, frame)
    return path


def test_bootstrap_resamples_within_each_task():
    # one task all 0, one all 1: every stratified resample holds three of each, so its IQM is
    # 0.5 and the interval is a point; pooled resampling would spread it over [0, 1]
    point, low, high = stratified_bootstrap_ci([np.zeros(3), np.ones(3)])
    assert (point, low, high) == (0.5, 0.5, 0.5)
    point, low, high = stratified_bootstrap_ci([np.zeros(1), np.ones(10)])  # 1 of 11 runs is 0
    assert point == low == high == 1.0


@pytest.mark.parametrize("sizes", [[3, 3, 3, 3], [10, 3, 10, 3], [1], [25, 1, 3], [2, 7, 1, 1, 5]])
def test_vectorized_resamples_draw_exactly_what_per_task_calls_would(sizes):
    rng = np.random.default_rng(7)
    looped = np.array([np.concatenate([rng.integers(0, n, n) for n in sizes]) for _ in range(300)])
    assert np.array_equal(stratified_resamples(np.random.default_rng(7), sizes, 300), looped)


def test_submit_merges_and_is_idempotent(tmp_path, results_file):
    board = tmp_path / "leaderboard.csv"
    assert submit(results_file, board) == (6, 0)
    assert submit(results_file, board) == (0, 6)
    assert len(read_results(board)) == 6
    changed = read_results(results_file)
    changed.loc[0, "mean_return"] += 1.0
    changed.loc[0, "normalized_score"] = ifo_bench.normalized_score(
        changed.loc[0, "env_id"], changed.loc[0, "mean_return"]
    )
    other = tmp_path / "other.csv"
    write_results(other, sealed(changed))
    with pytest.raises(ResultsError, match="row 2: this run is on the leaderboard with another result"):
        submit(other, board)


def test_submit_diagnostics_keeps_reference_lines_and_diagnostic_protocols_beside_the_board(
    tmp_path, results_file, capsys
):
    frame = read_results(results_file)
    line = frame.iloc[[0]].assign(agent="rl-env-reward", uses_env_reward=True)  # reads the task's reward
    board = tmp_path / "leaderboard.csv"
    for bad in (line, frame.iloc[[1]].assign(protocol="long", budget=3 * frame.loc[1, "budget"])):
        path = tmp_path / "bad.csv"
        write_results(path, bad)
        with pytest.raises(ResultsError, match="submit FILE --diagnostics"):
            submit(path, board)  # refused by the leaderboard, with the way to keep them
    diagnostics = tmp_path / "diagnostics.csv"
    path = tmp_path / "line.csv"
    write_results(path, sealed(line))
    assert main(["submit", str(path), "--leaderboard", str(board), "--diagnostics"]) == 0
    assert f"1 row(s) added to {diagnostics}" in capsys.readouterr().out
    assert not board.exists()
    kept = read_results(diagnostics, strict=True)
    assert kept[["agent", "uses_env_reward", "mean_return"]].values.tolist() == [
        ["rl-env-reward", True, line.iloc[0]["mean_return"]]
    ]
    assert submit(path, board, diagnostics=True) == (0, 1)  # idempotent
    with pytest.raises(ResultsError, match="belongs on the leaderboard, not among the diagnostics"):
        submit(results_file, board, diagnostics=True)
    wrong = tmp_path / "wrong.csv"
    write_results(wrong, line.assign(seed=77))
    with pytest.raises(ResultsError, match="not a run of the quick protocol"):  # the other checks still apply
        submit(wrong, board, diagnostics=True)


@pytest.mark.parametrize(
    "column, value, reason",
    [
        ("env_id", "IfO/Nope-v0", "unknown task"),
        ("protocol", "weekly", "unknown protocol"),
        ("protocol", "long", "the long protocol is a diagnostic or tuning protocol"),
        ("protocol", "tune", "the tune protocol is a diagnostic or tuning protocol"),
        ("seed", 77, "not a run of the quick protocol"),
        ("normalized_score", 0.5, "does not match its mean_return"),
        ("mean_return", 1e6, "does not match its mean_return"),
        ("status", "failed", "only finished runs"),
        ("env_steps", 10**9, "exceed the budget"),
        # values a lenient reader would coerce or accept (issue 14.4): refused, naming the column
        ("seed", "zero", "column seed: 'zero' is not an integer"),
        ("n_demos", "10.7", "column n_demos: '10.7' is not an integer"),
        ("env_steps", "lots", "column env_steps: 'lots' is not an integer"),
        ("env_steps", "-5", "env_steps -5 is negative"),
        ("wall_time_s", "-1.0", "wall_time_s -1.0 is negative"),
        ("mean_return", "", "column mean_return: '' is not a finite number"),
        ("mean_return", "inf", "column mean_return: 'inf' is not a finite number"),
        ("normalized_score", "high", "column normalized_score: 'high' is not a finite number"),
        ("uses_expert_actions", "maybe", "'maybe' is not True or False"),
        ("agent", "", "agent name '' is not allowed"),
        ("agent", "=1+1", "agent name '=1\\+1' is not allowed"),
        ("agent_version", "", "agent version '' is not allowed"),
        ("budget", "999", "budget 999 and eval_episodes 10 are not the protocol's"),
    ],
)
def test_bad_rows_are_refused_naming_row_and_reason(tmp_path, results_file, column, value, reason):
    frame = pd.read_csv(results_file, dtype=str, keep_default_na=False)  # as text: what a hand-edited file holds
    frame.loc[1, column] = str(value)
    bad = tmp_path / "bad.csv"
    frame.to_csv(bad, index=False)
    board = tmp_path / "leaderboard.csv"
    write_results(board, read_results(results_file).iloc[:1])
    before = board.read_bytes()
    with pytest.raises(ResultsError, match=f"row 3.*{reason}"):
        submit(bad, board)
    assert board.read_bytes() == before, "a refused submission changes nothing"


def test_duplicates_and_malformed_files_are_refused(tmp_path, results_file, capsys):
    frame = read_results(results_file)
    dup = tmp_path / "dup.csv"
    pd.concat([frame, frame.iloc[:1]]).to_csv(dup, index=False)
    with pytest.raises(ResultsError, match="duplicate run"):
        submit(dup, tmp_path / "board.csv")
    broken = tmp_path / "broken.csv"
    broken.write_text("agent,task\nx,y\n")
    assert main(["submit", str(broken), "--leaderboard", str(tmp_path / "board.csv")]) == 2
    assert "lacks the columns" in capsys.readouterr().out


def test_leaderboard_outputs(tmp_path, results_file):
    board = tmp_path / "leaderboard.csv"
    submit(results_file, board)
    assert main(["leaderboard", "--leaderboard", str(board)]) == 0
    for name in ("leaderboard.md", "aggregate.csv", "per_task.csv", "scores_state.png", "iqm.png", "profiles.csv",
                 "profiles_state.png", "improvement.csv"):
        assert (tmp_path / name).stat().st_size > 0
    profiles = pd.read_csv(tmp_path / "profiles.csv")
    assert ((profiles["ci_low"] <= profiles["fraction"]) & (profiles["fraction"] <= profiles["ci_high"])).all()
    pairs = pd.read_csv(tmp_path / "improvement.csv")
    assert len(pairs) and pairs["probability"].between(0, 1).all()
    agg = pd.read_csv(tmp_path / "aggregate.csv")
    assert ((agg["ci_low"] <= agg["iqm"]) & (agg["iqm"] <= agg["ci_high"])).all()
    stats = per_task(read_results(board)).set_index("agent")
    assert abs(stats.loc["random", "mean"]) < 0.1 and abs(stats.loc["expert", "mean"] - 1) < 0.05


def test_per_task_stats_are_the_mean_and_sample_std_over_seeds_of_finished_runs():
    scores = [0.0, 0.1, 0.9]  # skewed: mean 0.333, median 0.1
    frame = pd.DataFrame({"agent": "a", "obs_type": "state", "task": "Hopper", "n_demos": 10,
                          "status": ["ok", "ok", "ok", "failed"], "normalized_score": scores + [5.0]})
    row = per_task(frame).iloc[0]
    assert row["mean"] == pytest.approx(np.mean(scores)) and row["std"] == pytest.approx(np.std(scores, ddof=1))
    assert row["seeds"] == 3, "a failed run does not count"


def test_figure3_plot_is_written_once_a_papers_agent_is_on_the_board(tmp_path, results_file):
    from ifo_bench.leaderboard import plot

    frame = read_results(results_file)
    assert "figure3_state.png" not in {p.name for p in plot(frame, tmp_path)}, "no paper agent, no Figure 3"
    as_paper_agents = frame.assign(agent=frame["agent"].map({"random": "bco", "expert": "gaifo"}))
    written = {p.name for p in plot(pd.concat([frame, as_paper_agents]), tmp_path)}
    assert {"scores_state.png", "figure3_state.png", "iqm.png"} <= written
    assert (tmp_path / "figure3_state.png").stat().st_size > 0


def test_markdown_table_says_when_an_iqm_covers_fewer_tasks(results_file):
    from ifo_bench.leaderboard import markdown_table

    frame = read_results(results_file)
    expert = frame[frame["agent"] == "expert"]
    others = [t for t in ifo_bench.TASKS if t not in set(expert["task"])]
    expert_elsewhere = [expert.assign(task=task) for task in others]  # the expert on every task, random on one
    table = markdown_table(pd.concat([frame, *expert_elsewhere]))
    random_line = next(line for line in table.splitlines() if line.startswith("| random |"))
    expert_line = next(line for line in table.splitlines() if line.startswith("| expert |"))
    assert random_line.endswith("(1 of 4 tasks) |") and "tasks)" not in expert_line
    assert random_line.count("| - ") == 3  # the tasks it has not run are columns of "-", not left out


def test_a_task_no_agent_has_run_yet_stays_a_column(results_file):
    from ifo_bench.leaderboard import markdown_table

    table = markdown_table(read_results(results_file))  # one task's rows
    assert "| agent | " + " | ".join(ifo_bench.TASKS) + " | IQM [95% CI] |" in table


def test_markdown_table_marks_a_single_seed(results_file):
    from ifo_bench.leaderboard import markdown_table

    frame = read_results(results_file)
    one_seed = frame[(frame["agent"] == "expert") & (frame["seed"] == 0)]
    table = markdown_table(pd.concat([frame[frame["agent"] == "random"], one_seed]))
    expert_line = next(line for line in table.splitlines() if line.startswith("| expert |"))
    random_line = next(line for line in table.splitlines() if line.startswith("| random |"))
    column = 2 + list(ifo_bench.TASKS).index(one_seed["task"].iloc[0])  # the cells of the task they ran
    assert "(1 seed)" in expert_line and "±" not in expert_line.split("|")[column]
    assert "±" in random_line.split("|")[column]


def test_plots_of_a_large_board_keep_to_the_reference_agents_unless_asked():
    from ifo_bench.leaderboard import MAX_PLOTTED, PAPER_AGENTS, PLOT_AGENTS, plotted_agents

    small = pd.DataFrame({"agent": ["gaifo", "mine", "random"]})
    assert plotted_agents(small) == {"gaifo", "mine", "random"}
    large = pd.DataFrame({"agent": [f"agent-{k}" for k in range(MAX_PLOTTED)] + ["gaifo"]})
    assert plotted_agents(large) == set(PLOT_AGENTS)
    assert plotted_agents(large, ["agent-3"]) == set(PAPER_AGENTS) | {"agent-3"}


def test_submit_and_leaderboard_find_the_checkouts_record_from_anywhere_inside_it(tmp_path, monkeypatch):
    from ifo_bench import record

    checkout = tmp_path / "checkout"
    (checkout / "leaderboard").mkdir(parents=True)
    (checkout / "pyproject.toml").write_text("[project]\nname = 'ifo-bench'\n")
    (checkout / "leaderboard" / "leaderboard.csv").write_text("")
    (checkout / "agents" / "deep").mkdir(parents=True)
    monkeypatch.setattr(record, "__file__", str(tmp_path / "site" / "ifo_bench" / "record.py"))
    assert record.find_leaderboard(checkout / "agents" / "deep") == checkout / "leaderboard" / "leaderboard.csv"
    assert record.find_leaderboard(tmp_path) is None, "outside a checkout (and no editable install): none"
    monkeypatch.chdir(tmp_path)
    assert main(["submit", "whatever.csv"]) == 2
    assert not (tmp_path / "leaderboard").exists(), "no stray one-row record is made"


def test_figure4_is_drawn_for_pixel_rows_with_the_rl_reference_line(tmp_path, results_file, monkeypatch):
    from ifo_bench import leaderboard
    from ifo_bench.leaderboard import plot, reference_lines

    frame = read_results(results_file)
    pixel_id = TASK.replace("-v0", "-pixels-v0")
    pixels = frame.assign(
        env_id=pixel_id, obs_type="pixels", agent=frame["agent"].map({"random": "bco", "expert": "gaifo"})
    )
    line = pixels[pixels["agent"] == "gaifo"].assign(agent="rl-env-reward", uses_env_reward=True, protocol="pixels")
    write_results(tmp_path / "diagnostics.csv", line)
    assert reference_lines(line.assign(uses_env_reward=False)) == {}, "no env-reward runs, no line"
    assert reference_lines(read_results(tmp_path / "diagnostics.csv")) == {
        ("pixels", line["task"].iloc[0]): pytest.approx(line["normalized_score"].mean())}
    drawn = []
    original = leaderboard._score_bars
    monkeypatch.setattr(
        leaderboard, "_score_bars", lambda *a, **k: drawn.append((a[3].name, a[4])) or original(*a, **k)
    )
    written = {p.name for p in plot(pd.concat([frame, pixels]), tmp_path)}
    assert {"figure4_pixels.png", "scores_pixels.png", "scores_state.png"} <= written
    lines = dict(drawn)
    assert lines["figure4_pixels.png"] == {line["task"].iloc[0]: pytest.approx(line["normalized_score"].mean())}
    assert lines["scores_state.png"] == {}, "the pixel line is not drawn on the low-dim plots"


def test_the_reference_line_is_the_newest_version_of_the_trpo_line_alone(results_file):
    from ifo_bench.leaderboard import REFERENCE_LINE_AGENT, reference_lines

    run = read_results(results_file).iloc[[0]].assign(agent=REFERENCE_LINE_AGENT, uses_env_reward=True)
    rows = pd.concat([run.assign(agent_version="1.0", normalized_score=0.2),
                      run.assign(agent_version="10.0", normalized_score=0.9, seed=1),
                      run.assign(agent_version="2.0", normalized_score=0.5, seed=2),
                      run.assign(agent="rl-env-reward-ppo", agent_version="10.0", normalized_score=0.0, seed=3)])
    key = (run["obs_type"].iloc[0], run["task"].iloc[0])
    assert reference_lines(rows) == {key: pytest.approx(0.9)}, "10.0 is newer than 2.0; the PPO option is no line"
    assert reference_lines(rows[rows["agent_version"] != "10.0"]) == {key: pytest.approx(0.5)}


def test_a_file_from_before_the_uses_env_reward_column_reads_as_false(tmp_path, results_file):
    old = tmp_path / "old.csv"
    pd.read_csv(results_file, dtype=str, keep_default_na=False).drop(columns="uses_env_reward").to_csv(old, index=False)
    frame = read_results(old, strict=True)
    assert len(frame) == len(read_results(results_file)) and not frame["uses_env_reward"].any()
    board = tmp_path / "leaderboard.csv"
    assert submit(old, board)[0] == len(frame)


def test_submit_finished_only_leaves_out_a_sweeps_running_and_failed_rows(tmp_path, results_file, capsys):
    frame = read_results(results_file)
    claim = frame.iloc[[0]].assign(
        protocol="full",
        seed=7,
        status="running",
        error="claimed by pid 1 on host",
        mean_return=np.nan,
        normalized_score=np.nan,
        uses_expert_actions="",
        uses_env_reward="",
    )
    failed = frame.iloc[[1]].assign(
        protocol="full", seed=8, status="failed", error="boom", mean_return=np.nan, normalized_score=np.nan
    )
    mixed = tmp_path / "mixed.csv"
    write_results(mixed, pd.concat([frame, claim, failed], ignore_index=True))
    board = tmp_path / "leaderboard.csv"
    with pytest.raises(ResultsError, match="status is 'running'"):
        submit(mixed, board)
    assert submit(mixed, board, finished_only=True) == (len(frame), 0)
    assert main(["submit", str(mixed), "--leaderboard", str(board), "--finished-only"]) == 0
    assert f"0 row(s) added to {board}, {len(frame)} already there" in capsys.readouterr().out
