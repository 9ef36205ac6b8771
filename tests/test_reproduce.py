"""ifo-bench reproduce: rows re-run at their commits, in a worktree, and judged."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from ifo_bench.evaluate import run_one
from ifo_bench.reproduce import cpu_kind_of, reproduce, seed_spread, spread_rows, summary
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
    assert cpu_kind_of("vm (Linux x86_64, AMD EPYC (AVX512), 2 CPUs)") == "AMD EPYC (AVX512)"
    assert cpu_kind_of("vm (Linux x86_64, AMD EPYC (AVX2) then AMD EPYC (AVX512), 2 CPUs)") == \
        "AMD EPYC (AVX2) then AMD EPYC (AVX512)"  # a run resumed on another kind
    # rows from before the instruction set was recorded, and from before the model was
    assert cpu_kind_of("vm (Linux x86_64, Intel(R) Xeon(R) CPU @ 2.20GHz, 2 CPUs)") == "Intel(R) Xeon(R) CPU @ 2.20GHz"
    assert cpu_kind_of("vm (Linux x86_64, 2 CPUs)") == ""


def test_a_row_names_the_cpu_model_and_the_kernels_it_ran_on():
    from ifo_bench.demos import cpu_kind, cpu_kind_label

    row = run_one("random", "quick", CHEAP_ENV_ID, 10, 0)
    assert cpu_kind_of(row["machine"]) == cpu_kind_label()
    assert cpu_kind_label().endswith(f" ({cpu_kind()['torch_cpu_capability']})")


def test_a_row_of_kernels_this_cpu_has_is_re_run_under_them():
    from ifo_bench.reproduce import kernels_to_try

    here = "AMD EPYC (AVX512)"
    assert kernels_to_try("AMD EPYC (AVX512)", here) == [None]  # this CPU's own
    assert kernels_to_try("AMD EPYC (AVX2)", here) == ["AVX2"]  # a Zen 3's row on a Zen 5
    assert kernels_to_try("AMD EPYC", here) == [None, "AVX2", "DEFAULT"]  # the row's are one of these
    assert kernels_to_try("AMD EPYC (AVX512)", "AMD EPYC (AVX2)") == [None]  # kernels this CPU lacks
    assert kernels_to_try("Intel(R) Xeon(R) CPU @ 2.20GHz (AVX2)", here) == [None]  # another model
    assert kernels_to_try("AMD EPYC (AVX2) then AMD EPYC (AVX512)", here) == [None]
    assert kernels_to_try("", here) == [None]


def test_a_row_is_exact_under_the_kernels_it_recorded(tmp_path):
    """A row made under lower kernels than this CPU's (as on an older CPU of the same model)
    is re-run under them, through the commit's own CLI."""
    import os
    import subprocess
    import sys

    from ifo_bench.demos import cpu_kind
    from ifo_bench.envs.registration import task_of
    from ifo_bench.results import read_results

    if cpu_kind()["torch_cpu_capability"] == "DEFAULT":
        pytest.skip("this CPU has no kernels below its own")
    if not (REPO / ".git").exists():
        pytest.skip("needs the project's git checkout")
    out = tmp_path / "r.csv"
    subprocess.run([sys.executable, "-m", "ifo_bench", "evaluate", "random", "--protocol", "quick", "--tasks",
                    task_of(CHEAP_ENV_ID), "--demos", "10", "--seeds", "0", "--output",
                    str(out)], env={**os.environ, "ATEN_CPU_CAPABILITY": "default"}, check=True, capture_output=True)
    frame = read_results(out)
    assert cpu_kind_of(frame.iloc[0]["machine"]).endswith(" (DEFAULT)")
    [result] = reproduce(frame, frame, REPO, timeout_s=300)
    assert result.verdict == "exact (under ATEN_CPU_CAPABILITY=default, the row's kernels)", result.verdict


ROW = {"normalized_score": 0.5}


@pytest.mark.parametrize("machine, verdict", [
    ("vm (Linux x86_64, AMD EPYC (AVX512), 2 CPUs)", "DIFFERENT on the same CPU kind (+0.0100)"),
    ("vm (Linux x86_64, AMD EPYC (AVX2), 2 CPUs)", "within the seed spread (+0.010 against 0.050; another CPU kind)"),
    # a VM names a Zen 3 (AVX2) and a Zen 5 (AVX-512) "AMD EPYC" alike: a row that names the model only is no proof
    ("vm (Linux x86_64, AMD EPYC, 2 CPUs)",
     "within the seed spread (+0.010 against 0.050; the row does not record its kernels' instruction set)"),
    ("vm (Linux x86_64, AMD EPYC (AVX512) then AMD EPYC (AVX2), 2 CPUs)",
     "within the seed spread (+0.010 against 0.050; the run resumed on another CPU kind)"),
])
def test_only_a_run_made_wholly_on_this_cpu_kind_must_repeat_bit_for_bit(machine, verdict):
    from ifo_bench.reproduce import _verdict

    assert _verdict({**ROW, "machine": machine}, 0.51, 0.05, "AMD EPYC (AVX512)").startswith(verdict)
    assert _verdict({**ROW, "machine": machine}, 0.5, 0.05, "AMD EPYC (AVX512)") == "exact"
    assert _verdict({**ROW, "machine": machine}, 0.7, 0.05, "AMD EPYC (AVX512)").startswith(
        verdict.replace("within", "OUTSIDE").replace("+0.010", "+0.200").replace("+0.0100", "+0.2000"))


def test_a_row_re_run_under_its_own_kernels_must_repeat_bit_for_bit():
    from ifo_bench.reproduce import _verdict

    row = {**ROW, "machine": "vm (Linux x86_64, AMD EPYC (AVX2), 2 CPUs)"}
    assert _verdict(row, 0.51, 0.05, "AMD EPYC (AVX512)", "AVX2").startswith("DIFFERENT on the same CPU kind (+0.0100)")
    old = {**ROW, "machine": "vm (Linux x86_64, AMD EPYC, 2 CPUs)"}
    assert _verdict(old, 0.5, 0.05, "AMD EPYC (AVX512)", "AVX2") == \
        "exact (under ATEN_CPU_CAPABILITY=avx2, the row's kernels)"
    assert _verdict(old, 0.51, 0.05, "AMD EPYC (AVX512)", "DEFAULT", ["AVX512", "AVX2", "DEFAULT"]).endswith(
        "the row does not record its kernels' instruction set; not exact under AVX512, AVX2, DEFAULT either)")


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


def test_a_sampled_row_is_judged_against_the_spread_of_the_records_seeds():
    """A file holding one seed of a cell (a sample of the record, a fresh run) gives it no spread of its own:
    the record's other seeds of that agent, version, task and demo count do."""
    cell = {"agent": "gaifo", "agent_version": "2.0", "protocol": "full", "env_id": CHEAP_ENV_ID, "n_demos": 5,
            "status": "ok"}
    record = pd.DataFrame([{**cell, "seed": seed, "normalized_score": score}
                           for seed, score in ((0, 0.97), (1, 0.82), (2, 0.80))])
    sample = record.iloc[[2]].copy()
    row = sample.iloc[0].to_dict()
    assert seed_spread(sample, row) == 0.0
    spread = seed_spread(spread_rows(sample, record), row)
    assert spread == pytest.approx(record["normalized_score"].std())
    assert len(spread_rows(sample, record)) == 3  # the sampled row counted once
    assert spread_rows(sample, None) is sample
