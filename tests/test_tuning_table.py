"""scripts/tuning_table.py --choose: the pre-registered rule that picks a setting from its tuning
seeds (agents/configs/README.md), applied by a command instead of by hand."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[1]
SEEDS = [100, 101, 102, 103, 104]


@pytest.fixture()
def tuning_table(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT / "scripts"))
    import tuning_table

    return tuning_table


def _runs(label: str, scores: list[float], *, task: str = "Hopper", train: float = 0.8,
          seeds: list[int] = SEEDS) -> list[dict]:
    return [{"task": task, "agent": "gaifo", "label": label, "seed": seed, "score": score,
             "final_train_score": train, "final_d_imitator": 0.6, "options": ""}
             for seed, score in zip(seeds, scores, strict=True)]


def _verdicts(table: pd.DataFrame) -> dict[str, str]:
    return dict(zip(table["label"], table["verdict"], strict=True))


def test_the_highest_mean_that_falls_no_more_often_than_the_baseline_is_chosen(tuning_table):
    base = _runs("base", [0.7, 0.9, 0.9, 0.9, 0.9])  # one run below 0.8
    steady = _runs("steady", [0.85, 0.9, 0.85, 0.9, 0.9])  # mean 0.88, none below
    spiky = _runs("spiky", [1.0, 1.0, 1.0, 1.0, 0.5])  # mean 0.90, one below: as many as the baseline's
    table = tuning_table.choose(pd.DataFrame(base + steady + spiky), ["base", "steady", "spiky"])
    assert _verdicts(table) == {"base": "baseline", "steady": "eligible", "spiky": "chosen"}
    falls = _runs("falls", [1.0, 1.0, 1.0, 0.7, 0.75])  # mean 0.89, two below
    table = tuning_table.choose(pd.DataFrame(base + steady + falls), ["base", "steady", "falls"])
    assert _verdicts(table) == {"base": "baseline", "steady": "chosen",
                                "falls": "fails: 2 runs below 0.8 (baseline 1)"}


def test_the_baseline_stays_on_a_tie_and_where_nothing_passes(tuning_table):
    frame = pd.DataFrame(_runs("base", [0.9] * 5) + _runs("same", [0.9] * 5) + _runs("worse", [0.5] * 5))
    verdicts = _verdicts(tuning_table.choose(frame, ["base", "same", "worse"]))
    assert verdicts == {"base": "chosen (the baseline)", "same": "eligible",
                        "worse": "fails: 5 runs below 0.8 (baseline 0)"}


def test_a_setting_short_of_a_seed_cannot_be_chosen_and_nothing_is_while_the_baseline_is(tuning_table):
    frame = pd.DataFrame(_runs("base", [0.5] * 5) + _runs("best", [1.0] * 4, seeds=SEEDS[:4])
                         + _runs("other_seeds", [1.0] * 5, seeds=[100, 101, 102, 103, 105]))
    verdicts = _verdicts(tuning_table.choose(frame, ["base", "best", "other_seeds"]))
    assert verdicts["best"] == "incomplete: 4 of 5 seeds"
    assert verdicts["other_seeds"] == ("not comparable: seeds 100, 101, 102, 103, 105, the baseline's 100, 101, 102, "
                                      "103, 104")
    assert verdicts["base"] == "chosen (the baseline)"
    frame = pd.DataFrame(_runs("base", [0.5] * 4, seeds=SEEDS[:4]) + _runs("best", [1.0] * 5))
    verdicts = _verdicts(tuning_table.choose(frame, ["base", "best"]))
    assert verdicts == {"base": "incomplete: 4 of 5 seeds", "best": "no choice: the baseline has 4 of 5 seeds"}


def test_each_task_is_chosen_for_against_its_own_baseline(tuning_table):
    frame = pd.DataFrame(_runs("hopper-base", [0.9] * 5) + _runs("hopper-new", [0.95] * 5)
                         + _runs("walker-base", [0.95] * 5, task="Walker2D") + _runs("walker-new", [0.9] * 5,
                                                                                     task="Walker2D"))
    table = tuning_table.choose(frame, ["hopper-base", "hopper-new", "walker-base", "walker-new"])
    assert _verdicts(table) == {"hopper-base": "baseline", "hopper-new": "chosen", "walker-base":
                                "chosen (the baseline)", "walker-new": "eligible"}
    assert list(table["baseline"]) == ["hopper-base"] * 2 + ["walker-base"] * 2


def test_a_choice_its_training_curve_contradicts_is_said_so(tuning_table):
    frame = pd.DataFrame(_runs("base", [0.8] * 5, train=0.85) + _runs("new", [0.95] * 5, train=0.7))
    assert _verdicts(tuning_table.choose(frame, ["base", "new"]))["new"] == (
        "chosen; its mean training score is below the baseline's")


def test_an_unknown_label_is_named(tuning_table):
    frame = pd.DataFrame(_runs("base", [0.8] * 5))
    with pytest.raises(SystemExit, match="'nosuch'"):
        tuning_table.choose(frame, ["base", "nosuch"])


def test_the_late_training_return_is_the_mean_over_the_last_tenth_of_the_steps(tuning_table):
    steps = list(range(1000, 100_001, 1000))  # 100 points; the last tenth is the points past 90,000 steps
    curve = pd.DataFrame({"env_steps": steps, "train_return": [0.0 if s <= 90_000 else float(s) for s in steps]})
    assert tuning_table.late_train_return(curve) == pytest.approx(sum(range(91_000, 100_001, 1000)) / 10)
    curve.loc[curve["env_steps"] == 95_000, "train_return"] = float("nan")  # a point where no episode ended
    assert tuning_table.late_train_return(curve) == pytest.approx((sum(range(91_000, 100_001, 1000)) - 95_000) / 9)
    assert tuning_table.late_train_return(curve, fraction=0.5) == pytest.approx(curve["train_return"][50:].mean())
    assert pd.isna(tuning_table.late_train_return(pd.DataFrame({"env_steps": steps})))
