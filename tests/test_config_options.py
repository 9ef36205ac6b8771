"""Config options on a command line (``--set SECTION.KEY=VALUE``: ifo_bench/config_options.py)
and tuning runs' refusal to mix computations in one label (scripts/tune.py)."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pandas as pd
import pytest

from ifo_bench.config_options import command_line_options, options_arguments, parse_options

ROOT = Path(__file__).resolve().parent.parent


def test_options_are_toml_values_by_section():
    settings = ["rl.max_kl=0.03", 'rl.returned_policy="tail_average"', "adversarial.hidden=[64, 64]",
                "rl.normalize_obs=true"]
    assert parse_options(settings) == {"rl": {"max_kl": 0.03, "returned_policy": "tail_average",
                                              "normalize_obs": True},
                                       "adversarial": {"hidden": [64, 64]}}
    # the --set arguments written for a command give the same options back through a shell
    words = shlex.split(options_arguments(settings))
    assert parse_options(words[1::2]) == parse_options(settings) and set(words[::2]) == {"--set"}


@pytest.mark.parametrize("setting, message", [
    ("max_kl=0.03", "--set takes SECTION.KEY=VALUE, not 'max_kl=0.03'"),
    ("rl.max_kl", "--set takes SECTION.KEY=VALUE, not 'rl.max_kl'"),
    (".max_kl=1", "--set takes SECTION.KEY=VALUE"),
    ("rl.returned_policy=tail_average", "is not a TOML value (strings need quotes)"),
])
def test_a_malformed_option_is_named(setting, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        parse_options([setting])
    with pytest.raises(SystemExit, match=re.escape(message)):
        command_line_options([setting])


def test_a_tuning_label_refuses_rows_of_other_code(tmp_path, monkeypatch):
    """A label's rows are one computation: a run of other code (no replay-check link) is
    refused before it starts, with the replay-check that would link it, options included."""
    monkeypatch.syspath_prepend(str(ROOT / "scripts"))
    import tune

    monkeypatch.setattr(tune, "TUNING_DIR", tmp_path)
    row = pd.read_csv(ROOT / "scripts" / "tuning_runs" / "gaifo-hopper-tailavg.csv").iloc[:1].copy()
    row["code_sha256"] = "f" * 64  # made by code that no link ties to this checkout's
    row["seed"] = 101
    row.to_csv(tmp_path / "label.csv", index=False)
    with pytest.raises(SystemExit) as refused:
        tune.main(["gaifo", "--task", "Hopper", "--seed", "100", "--label", "label",
                   "--set", 'rl.returned_policy="tail_average"'])
    message = " ".join(str(refused.value).split())
    assert "made with other code" in message and "ifo-bench replay-check gaifo --tasks Hopper" in message
    assert "--set 'rl.returned_policy=\"tail_average\"'" in message
    assert len(pd.read_csv(tmp_path / "label.csv")) == 1  # nothing written
