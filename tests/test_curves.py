"""Learning curves: recorded by the harness (steps, wall time, the training episodes' true
returns) with the agents' own metrics, written beside the results, carried to the
leaderboard by submit, and turned into the sample-efficiency table and plot."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from ifo_bench.cli import main
from ifo_bench.curves import curves_dir, late_means, read_curves, time_to_threshold, write_curve
from ifo_bench.envs.registration import task_of
from ifo_bench.evaluate import sweep
from ifo_bench.record import submit
from ifo_bench.references import load_references
from ifo_bench.results import read_results, write_results
from ifo_bench.scoring import normalized_score
from shipped import CHEAP_ENV_ID, sealed

TASK = task_of(CHEAP_ENV_ID)

AGENT = '''
import json

import numpy as np


class CurveAgent:
    """Steps 300 zero actions, recording a point every 50 steps (the harness adds the true returns)."""

    name = "curve-agent"
    version = "1"

    def train(self, context):
        env = context.make_env()
        env.reset(seed=0)
        for step in range(1, 301):
            obs, _, terminated, truncated, _ = env.step(np.zeros(env.action_space.shape, np.float32))
            if terminated or truncated:
                env.reset()
            if step % 50 == 0:
                context.record_progress(loss=1.0 / step)
        return lambda obs: np.zeros(env.action_space.shape, np.float32)
'''


def test_time_to_threshold_uses_the_smoothed_score():
    curve = pd.DataFrame({"env_steps": [10, 20, 30, 40], "wall_time_s": [1.0, 2.0, 3.0, 4.0],
                          "train_score": [0.0, 1.0, 1.0, 1.0]})
    assert time_to_threshold(curve, 0.9, window=1) == (20.0, 2.0)
    assert time_to_threshold(curve, 0.9, window=2) == (30.0, 3.0)  # (1 + 1) / 2 first at step 30
    assert np.isnan(time_to_threshold(curve.assign(train_score=0.5), 0.9)[0])


def test_late_means_average_the_last_part_of_a_run_in_step_order():
    curve = pd.DataFrame({"env_steps": [40, 10, 30, 20], "d_imitator_before": [1.0, 0.0, 0.5, 0.2]})
    assert late_means(curve, ["d_imitator_before"], fraction=0.5) == {"d_imitator_before": 0.75}
    assert late_means(curve, ["d_imitator_before"], fraction=0.1) == {"d_imitator_before": 1.0}  # at least one point
    assert np.isnan(late_means(curve, ["policy_std"])["policy_std"])
    with pytest.raises(ValueError, match="fraction"):
        late_means(curve, ["d_imitator_before"], fraction=0)


def test_points_without_training_episodes_get_no_score(tmp_path):
    from ifo_bench.curves import write_curve

    row = {"agent": "a", "agent_version": "1", "protocol": "quick", "env_id": CHEAP_ENV_ID, "n_demos": 10, "seed": 0}
    refs = load_references()[TASK]
    path = write_curve(tmp_path / "r.csv", row, [{"env_steps": 10, "loss": 1.0},
                                                 {"env_steps": 20, "train_return": refs["expert"]["mean"]}])
    curve = pd.read_csv(path)
    assert np.isnan(curve["train_score"].iloc[0]) and curve["train_score"].iloc[1] == pytest.approx(1.0)


def test_curves_go_from_a_sweep_to_the_leaderboard_and_its_efficiency_table(tmp_path):
    agent = tmp_path / "curve_agent.py"
    agent.write_text(AGENT)
    results = tmp_path / "results" / "r.csv"
    sweep(str(agent), "quick", [(CHEAP_ENV_ID, 10, 0)], results)
    curve_files = list(curves_dir(results).glob("*.csv"))
    assert len(curve_files) == 1
    curves = read_curves(results)
    assert list(curves["env_steps"]) == [50, 100, 150, 200, 250, 300]
    assert list(curves["loss"]) == pytest.approx([1.0 / s for s in range(50, 301, 50)])
    scored = curves.dropna(subset=["train_return"])
    assert len(scored) and (scored["train_score"] == [normalized_score(CHEAP_ENV_ID, r)
                                                      for r in scored["train_return"]]).all()
    # the efficiency table from a curve that reaches the expert (written here: a run's own curve is the harness's)
    refs = load_references()[TASK]
    [row] = read_results(results).to_dict("records")
    write_curve(
        results,
        row,
        [
            {
                "env_steps": s,
                "wall_time_s": s / 100,
                "loss": 1.0 / s,
                "train_return": refs["expert"]["mean"] if s >= 100 else refs["random"]["mean"],
            }
            for s in range(50, 301, 50)
        ],
    )
    write_results(results, sealed(read_results(results), results))  # as if the run had recorded that curve
    curve_files = list(curves_dir(results).glob("*.csv"))

    board = tmp_path / "board" / "leaderboard.csv"
    assert submit(results, board) == (1, 0)
    assert (board.parent / "curves" / curve_files[0].name).read_bytes() == curve_files[0].read_bytes()
    assert main(["leaderboard", "--leaderboard", str(board)]) == 0
    efficiency = pd.read_csv(board.parent / "efficiency.csv")
    row = efficiency.iloc[0]
    assert (row["agent"], row["task"], row["runs"], row["reached"]) == ("curve-agent", TASK, 1, 1)
    assert row["median_env_steps"] == 300  # the 5-point running mean first reaches 0.9 at step 300
    assert (board.parent / "learning_curves.png").stat().st_size > 0


STEPPING_AGENT = """
import os
import json

import numpy as np


class Stepper:
    name = "stepper"
    version = "1"

    def train(self, context):
        env = context.make_env()
        env.reset(seed=0)
        while context.steps_left:
            if any(env.step(np.zeros(1, dtype=np.float32))[2:4]):
                env.reset()
            if context.steps_used % 200 == 0:
                context.record_progress(loss=0.0)
        if context.seed == 1:  # the run's whole process dies (here: killed) after recording its whole curve
            os.kill(os.getppid(), 9)
            os._exit(1)
        return lambda obs: np.zeros(1, dtype=np.float32)
"""


def test_progress_is_shown_as_the_run_goes_and_a_dead_runs_curve_is_kept(tmp_path, monkeypatch, capsys):
    from ifo_bench import protocol
    from ifo_bench.cli import main
    from ifo_bench.curves import partial_curve_path

    monkeypatch.setitem(protocol.STEP_BUDGETS, task_of(CHEAP_ENV_ID), 2000)
    agent = tmp_path / "stepper.py"
    agent.write_text(STEPPING_AGENT)
    out = tmp_path / "r.csv"
    assert (
        main(["evaluate", str(agent), "--tasks", task_of(CHEAP_ENV_ID), "--seeds", "0", "1", "--output", str(out)]) == 1
    )
    printed = capsys.readouterr().out
    for tenth in (10, 50, 100):  # not a terminal: a line per tenth of the budget
        assert f"{CHEAP_ENV_ID} demos=10 seed=0: {tenth}% (" in printed
    assert "2,000/2,000 steps" in printed
    key = {"agent": "stepper", "agent_version": "1", "protocol": "quick", "env_id": CHEAP_ENV_ID, "n_demos": 10}
    assert not partial_curve_path(out, {**key, "seed": 0}).exists(), "a finished run's curve is its CSV"
    kept = partial_curve_path(out, {**key, "seed": 1}).read_text().splitlines()
    assert len(kept) == 10, "the run that died keeps the points it recorded"
    main(
        [
            "evaluate",
            str(agent),
            "--tasks",
            task_of(CHEAP_ENV_ID),
            "--seeds",
            "1",
            "--output",
            str(out),
            "--retry-failed",
        ]
    )
    again = partial_curve_path(out, {**key, "seed": 1}).read_text().splitlines()
    steps = [json.loads(line)["env_steps"] for line in kept]
    assert [json.loads(line)["env_steps"] for line in again] == steps, (
        "a retried run's partial curve is its own, not appended to the dead attempt's")


def test_efficiency_keeps_pixel_runs_apart_from_the_low_dim_ones():
    """A pixel run of a task was pooled with the low-dim runs of the same task (3/13 runs)."""
    from ifo_bench.curves import efficiency

    def run(obs_type: str, seed: int, reaches: bool) -> pd.DataFrame:
        score = [0.1, 0.5, 0.95, 0.97, 0.99, 1.0, 1.0] if reaches else [0.1] * 7
        return pd.DataFrame({"env_steps": range(100, 800, 100), "wall_time_s": range(1, 8), "train_score": score,
                             "agent": "a", "protocol": "pixels" if obs_type == "pixels" else "quick",
                             "task": "Hopper", "obs_type": obs_type, "n_demos": 10, "seed": seed})

    curves = pd.concat([run("state", 0, True), run("state", 1, True), run("pixels", 0, False)], ignore_index=True)
    table = efficiency(curves).set_index("obs_type")
    assert table.loc["state", ["runs", "reached"]].tolist() == [2, 2]
    assert table.loc["pixels", ["runs", "reached"]].tolist() == [1, 0]
