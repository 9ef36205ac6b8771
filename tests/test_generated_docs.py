"""The README's and docs/' generated tables are those the record gives now: a submission
that lands without `python scripts/update_readme.py` fails here, not in a reader's hands."""

from pathlib import Path

import pandas as pd
import pytest

from ifo_bench.record import read_record
from scripts_loader import load_script

ROOT = Path(__file__).resolve().parents[1]




update_readme = load_script("update_readme")


@pytest.mark.parametrize("page", list(update_readme.BLOCKS), ids=lambda p: str(p.relative_to(ROOT)))
def test_the_generated_blocks_match_the_record(page):
    assert page.read_text() == update_readme.regenerated(page, update_readme.BLOCKS[page]), (
        f"{page.relative_to(ROOT)} is behind leaderboard/ or ifo_bench/data: run python scripts/update_readme.py")


def test_a_page_without_its_block_is_refused(tmp_path):
    page = ROOT / "docs" / "results.md"
    stripped = tmp_path / "results.md"
    stripped.write_text(page.read_text().replace("<!-- variants -->\n", "").replace("<!-- /variants -->\n", ""))
    with pytest.raises(SystemExit, match="results.md has no <!-- variants -->"):
        update_readme.regenerated(stripped, update_readme.BLOCKS[page])


def test_each_variant_is_compared_with_its_base_on_the_same_seeds():
    ok = read_record(ROOT / "leaderboard" / "leaderboard.csv").query(
        "status == 'ok' and obs_type == 'state' and n_demos == 10")
    table = update_readme.variants_table().splitlines()
    compared = 0
    for (variant, task), runs in ok[ok["agent"].isin(list(update_readme.VARIANT_BASES))].groupby(["agent", "task"]):
        base = ok[(ok["agent"] == update_readme.VARIANT_BASES[variant]) & (ok["task"] == task)
                  & ok["seed"].isin(runs["seed"])]
        matched = runs[runs["seed"].isin(base["seed"])]
        difference = matched["normalized_score"].mean() - base["normalized_score"].mean()
        [line] = [line for line in table if line.startswith(f"| {task} | {variant} |")]
        assert line.endswith(f"| {difference:+.2f} |")
        compared += 1
    assert compared > 0, "the record has variant rows"


def _state_runs(rows):
    """A stand-in for the record's finished low-dim runs: (agent, task, n_demos, score, settings hash)."""
    return pd.DataFrame(rows, columns=["agent", "task", "n_demos", "normalized_score", "settings_sha256"])


def _patch_runs(monkeypatch, runs):
    monkeypatch.setattr(update_readme, "_finished_state_runs",
                        lambda n_demos=None: runs if n_demos is None else runs[runs["n_demos"] == n_demos])


def test_the_2_1_targets_allow_one_seed_below_0_8_and_not_two(monkeypatch):
    one_low = [("gaifo", "Hopper", 10, s, "") for s in [1.0] * 9 + [0.7]]
    two_low = [("gaifo", "Walker2D", 10, s, "") for s in [1.0] * 8 + [0.79, 0.79]]
    gail = [("gail", task, 10, 0.96, "") for task in ("Hopper", "Walker2D")]
    _patch_runs(monkeypatch, _state_runs(one_low + two_low + gail))
    lines = update_readme.targets_2_1_table().splitlines()
    [hopper] = [line for line in lines if line.startswith("| Hopper |")]
    [walker] = [line for line in lines if line.startswith("| Walker2D |")]
    # means 0.97 and 0.958: both >= 0.9 and within 0.05 of GAIL's 0.96; only the seeds below 0.8 differ
    assert hopper.split(" | ")[3:6] == ["1", "0.96 (1)", "met"]
    assert walker.split(" | ")[3:6] == ["2", "0.96 (1)", "**missed**"]
    assert hopper.split(" | ")[7] == walker.split(" | ")[7] == "met"


def test_the_2_1_targets_say_which_settings_each_tasks_rows_ran_with(monkeypatch):
    from ifo_bench.agent import resolve_agent
    from ifo_bench.identity import settings_sha256

    shipped = settings_sha256(resolve_agent("gaifo").settings("IfO/Hopper-v0"))
    _patch_runs(monkeypatch, _state_runs([
        ("gaifo", "Hopper", 10, 0.9, shipped), ("gaifo", "Hopper", 1, 0.9, shipped), ("gaifo", "Hopper", 10, 0.9, ""),
        ("gail", "Hopper", 10, 0.9, "0" * 64), ("gaifo", "Walker2D", 10, 0.9, shipped),
        ("gail", "Walker2D", 10, 0.9, settings_sha256(resolve_agent("gail").settings("IfO/Walker2D-v0"))),
    ]))
    assert update_readme._settings_kind("gaifo", "Hopper") == "mixed (2 shipped)"
    assert update_readme._settings_kind("gail", "Hopper") == "older"
    assert update_readme._settings_kind("gaifo", "Walker2D") == "older"  # Hopper's hash is not Walker2D's
    assert update_readme._settings_kind("gail", "Walker2D") == "shipped"
    assert update_readme._settings_kind("gaifo", "InvertedDoublePendulum") == "not run"
