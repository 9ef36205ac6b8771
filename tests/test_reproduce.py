"""ifo-bench reproduce: rows re-run at their commits, in a worktree, and judged."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from ifo_bench.evaluate import run_one
from ifo_bench.reproduce import cpu_kind_of, reproduce, summary
from shipped import CHEAP_ENV_ID

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.skipif(not (REPO / ".git").exists(), reason="needs the project's git checkout")
def test_rows_are_re_run_at_their_commit_and_judged():
    rows = [run_one("random", "quick", CHEAP_ENV_ID, 10, seed) for seed in (0, 1, 2)]
    for row in rows:
        row.pop("_progress")
    frame = pd.DataFrame(rows)
    frame.loc[1, "normalized_score"] += 0.25  # a forged score
    frame.loc[2, "git_commit"] += "-dirty"
    results = reproduce(frame, frame, REPO, timeout_s=300)
    verdicts = [r.verdict for r in results]
    assert verdicts[0] == "exact", verdicts
    assert verdicts[1].startswith("DIFFERENT on the same CPU kind (-0.2500)"), verdicts
    assert verdicts[2].startswith("could not run: no clean commit recorded"), verdicts
    assert summary(results) == {"exact": 1, "within": 0, "OUTSIDE": 0, "DIFFERENT": 1, "could not run": 1}


def test_the_cpu_kind_is_read_from_a_rows_machine():
    assert cpu_kind_of("vm (Linux x86_64, Intel(R) Xeon(R) CPU @ 2.20GHz, 2 CPUs)") == "Intel(R) Xeon(R) CPU @ 2.20GHz"
    assert cpu_kind_of("vm (Linux x86_64, 2 CPUs)") == ""  # rows from before the model was recorded


def test_the_cli_reports_and_exits_non_zero_for_a_row_it_cannot_repeat(tmp_path, capsys):
    from ifo_bench.cli import main
    from ifo_bench.results import write_results

    row = run_one("random", "quick", CHEAP_ENV_ID, 10, 0)
    row.pop("_progress")
    row["git_commit"] = "0" * 40  # no such commit
    path = tmp_path / "r.csv"
    write_results(path, pd.DataFrame([row]))
    assert main(["reproduce", str(path)]) == 1
    assert "could not run: git worktree failed" in " ".join(capsys.readouterr().out.split())
