"""The README's and docs/' generated tables are those the record gives now: a submission
that lands without `python scripts/update_readme.py` fails here, not in a reader's hands."""

from pathlib import Path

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
