"""The tuning runs as a Markdown table: every setting tried (``scripts/tuning_runs/<label>``), per
task and tuning seed, with its evaluation score and its learning curve's last training score.

    python scripts/tuning_table.py            # prints the table (agents/configs/README.md quotes it)

Options are shown as they differ from the shipped files at the time of the run; the rows are
sorted by task, agent and label. Nothing here reads a protocol seed.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pandas as pd

from ifo_bench.curves import read_curves
from ifo_bench.results import read_results

TUNING_DIR = Path(__file__).parent / "tuning_runs"


def final_train_score(curve: pd.DataFrame, window: int = 20) -> float:
    """Mean training score over the run's last ``window`` points (its stochastic policy)."""
    scores = curve["train_score"].dropna() if "train_score" in curve else pd.Series(dtype=float)
    return float(scores.tail(window).mean()) if len(scores) else float("nan")


def options_text(options: dict) -> str:
    return ", ".join(f"{section}.{key}={value}" for section, values in sorted(options.items())
                     for key, value in sorted(values.items())) or "(shipped files)"


def tuning_rows() -> pd.DataFrame:
    rows = []
    for results in sorted(TUNING_DIR.glob("*.csv")):
        label = results.stem
        options = json.loads((TUNING_DIR / f"{label}.json").read_text())
        frame = read_results(results)
        curves = read_curves(results)
        for run in frame[frame["status"] == "ok"].to_dict("records"):
            curve = (
                curves[(curves["env_id"] == run["env_id"]) & (curves["seed"] == run["seed"])] if len(curves) else curves
            )
            rows.append({"task": run["task"], "agent": run["agent"], "label": label, "seed": run["seed"],
                         "score": run["normalized_score"], "final_train_score": final_train_score(curve),
                         "options": options_text(options)})
    return pd.DataFrame(rows).sort_values(["task", "agent", "label", "seed"]).reset_index(drop=True)


def main() -> int:
    frame = tuning_rows()
    print(
        "| task | agent | setting (label) | seed | score | training score, last 20 points "
        "| options over the shipped files |"
    )
    print("|---|---|---|---:|---:|---:|---|")
    for r in frame.itertuples():
        print(
            f"| {r.task} | {r.agent} | {r.label} | {r.seed} | {r.score:.2f} | {r.final_train_score:.2f} | {r.options} |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
