"""The tuning runs as a Markdown table: every setting tried (``scripts/tuning_runs/<label>``), per
task and tuning seed, with its evaluation score and its learning curve's last training score.

    python scripts/tuning_table.py            # prints the table (agents/configs/README.md quotes it)
    python scripts/tuning_table.py --labels gail-double-2.0-final gail-double-d5-final   # one row per setting

``--labels``: one row per setting across its tuning seeds, as agents/configs/README.md's
comparisons show them: the scores per seed and their mean, the training score over the last
20 curve points per seed and its mean, the mean training return over the last 10% of each
run's env steps (what the pixel D pairs' rules in scripts/figure4_queue.txt compare) and D's
mean score of the imitator's batches over the last 10% of each curve (``d_imitator_before``;
near 0.5: D no longer tells them apart).

``--choose``: applies the rule that agents/configs/README.md writes down before an ablation's
last seeds land, per task (the first label given of each task is its baseline, the shipped
setting): the setting with the highest mean score over all ``--seeds`` tuning seeds, provided
no more of its runs are below ``--below`` than the baseline's; the baseline stays where none
passes (or ties it). A setting short of a seed cannot be chosen, and nothing is chosen while
the baseline is; a choice whose mean training score is below the baseline's is said so.

    python scripts/tuning_table.py --choose --labels gaifo-hopper-2.0-final gaifo-hopper-tailavg gaifo-hopper-klfinal

Options are shown as they differ from the shipped files at the time of the run; the rows are
sorted by task, agent and label. Nothing here reads a protocol seed.
"""

from __future__ import annotations

import argparse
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


def late_train_return(curve: pd.DataFrame, fraction: float = 0.1) -> float:
    """Mean training return (the true return of the training episodes, as the harness
    records it) over the points in the last ``fraction`` of the run's env steps."""
    if "train_return" not in curve or curve.empty:
        return float("nan")
    late = curve[curve["env_steps"] > (1 - fraction) * curve["env_steps"].max()]["train_return"].dropna()
    return float(late.mean()) if len(late) else float("nan")


def final_d_imitator(curve: pd.DataFrame, fraction: float = 0.1) -> float:
    """D's mean score of the imitator's batches over the last ``fraction`` of the curve."""
    if "d_imitator_before" not in curve or curve.empty:
        return float("nan")
    return float(curve["d_imitator_before"].tail(max(1, int(len(curve) * fraction))).mean())


def label_runs(frame: pd.DataFrame, label: str) -> pd.DataFrame:
    """The finished tuning runs labelled ``label`` (raises ``SystemExit`` naming it if none)."""
    runs = frame[frame["label"] == label]
    if runs.empty:
        raise SystemExit(f"no finished tuning run is labelled {label!r} in {TUNING_DIR}")
    return runs


def setting_rows(frame: pd.DataFrame, labels: list[str]) -> list[str]:
    """One Markdown row per label: its seeds' scores, training scores, late training returns
    and D at the end."""
    def each(values, digits: int = 2) -> str:
        return " / ".join(f"{v:.{digits}f}" for v in values)

    lines = []
    for label in labels:
        runs = label_runs(frame, label).sort_values("seed")
        seeds = ", ".join(str(s) for s in runs["seed"])
        lines.append(f"| `{label}` ({seeds}) | {each(runs['score'])} | {runs['score'].mean():.2f} | "
                     f"{each(runs['final_train_score'])} | {runs['final_train_score'].mean():.2f} | "
                     f"{each(runs['late_train_return'], 1)} | {runs['late_train_return'].mean():.1f} | "
                     f"{each(runs['final_d_imitator'])} |")
    return lines


def choose(frame: pd.DataFrame, labels: list[str], *, seeds: int = 5, below: float = 0.8) -> pd.DataFrame:
    """The pre-registered choice among ``labels`` per task: one row per label with its
    ``seeds_run``, ``mean``, ``train_mean``, runs ``below`` the threshold, ``verdict``
    (``chosen``, ``baseline``, ``eligible``, or why not) and its task's ``baseline``.

    The first label of each task is that task's baseline. A label must have run exactly the
    baseline's tuning seeds, ``seeds`` of them, to be compared; it passes with no more runs
    below ``below`` than the baseline; the passing label with the highest mean is chosen
    (the baseline on a tie).

    Raises:
        SystemExit: a label has no finished tuning run.
    """
    rows = []
    for label in labels:
        runs = label_runs(frame, label)
        rows.append({"task": runs["task"].iloc[0], "label": label, "seed_set": tuple(sorted(runs["seed"])),
                     "seeds_run": len(runs), "mean": runs["score"].mean(),
                     "train_mean": runs["final_train_score"].mean(), "below": int((runs["score"] < below).sum())})
    table = pd.DataFrame(rows)
    table["baseline"] = table.groupby("task", sort=False)["label"].transform("first")
    verdicts = []
    for _, group in table.groupby("task", sort=False):
        base = group.iloc[0]
        base_complete = base["seeds_run"] == seeds
        for row in group.itertuples():
            if row.seeds_run != seeds:
                verdicts.append((row.Index, f"incomplete: {row.seeds_run} of {seeds} seeds"))
            elif not base_complete:
                verdicts.append((row.Index, f"no choice: the baseline has {base['seeds_run']} of {seeds} seeds"))
            elif row.seed_set != base["seed_set"]:
                verdicts.append((row.Index, f"not comparable: seeds {', '.join(map(str, row.seed_set))}, the "
                                 f"baseline's {', '.join(map(str, base['seed_set']))}"))
            elif row.label == base["label"]:
                verdicts.append((row.Index, "baseline"))
            elif row.below > base["below"]:
                verdicts.append((row.Index, f"fails: {row.below} runs below {below} (baseline {base['below']})"))
            else:
                verdicts.append((row.Index, "eligible"))
    table["verdict"] = pd.Series(dict(verdicts))
    for _, group in table.groupby("task", sort=False):
        passing = group[group["verdict"].isin(["baseline", "eligible"])]
        if passing.empty or "baseline" not in set(passing["verdict"]):
            continue
        best = passing["mean"].max()
        winner = passing[passing["mean"] == best].index[0]  # the baseline comes first: it keeps a tie
        table.loc[winner, "verdict"] = "chosen" + (" (the baseline)" if winner == group.index[0] else "")
        if winner != group.index[0] and table.loc[winner, "train_mean"] < group.iloc[0]["train_mean"]:
            table.loc[winner, "verdict"] += "; its mean training score is below the baseline's"
    return table.drop(columns="seed_set")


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
                         "late_train_return": late_train_return(curve),
                         "final_d_imitator": final_d_imitator(curve), "options": options_text(options)})
    return pd.DataFrame(rows).sort_values(["task", "agent", "label", "seed"]).reset_index(drop=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--labels", nargs="+", help="one row per setting (its tuning seeds side by side)")
    parser.add_argument("--choose", action="store_true",
                        help="apply the pre-registered choice to --labels (each task's first label is its baseline)")
    parser.add_argument("--seeds", type=int, default=5, help="tuning seeds each setting needs for --choose (5)")
    parser.add_argument("--below", type=float, default=0.8, help="--choose counts the runs below this score (0.8)")
    args = parser.parse_args(argv)
    if args.choose and not args.labels:
        parser.error("--choose needs --labels: each task's baseline first, then the settings it is compared with")
    frame = tuning_rows()
    if args.choose:
        table = choose(frame, args.labels, seeds=args.seeds, below=args.below)
        print(f"| task | setting (label) | seeds | mean score | runs below {args.below} | mean training score "
              "| verdict |")
        print("|---|---|---:|---:|---:|---:|---|")
        for r in table.itertuples():
            print(f"| {r.task} | `{r.label}` | {r.seeds_run} | {r.mean:.2f} | {r.below} | {r.train_mean:.2f} "
                  f"| {r.verdict} |")
        return 0
    if args.labels:
        print("| setting (label, seeds) | scores | mean | training score, last 20 points | mean "
              "| training return, last 10% of the steps | mean | D on the imitator at the end |")
        print("|---|---|---:|---|---:|---|---:|---|")
        print("\n".join(setting_rows(frame, args.labels)))
        return 0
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
