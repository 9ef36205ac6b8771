"""Regenerate the generated tables of the README and docs/ (between <!-- name --> and
<!-- /name --> markers).

    python scripts/update_readme.py

- ``references`` (docs/experts-and-demos.md): per task, sizes, episode length, frozen random and expert returns and
  demo counts, from ifo_bench/data (each number's command is in references.json and the
  demo manifests);
- ``leaderboard`` (README.md): leaderboard/leaderboard.md, made by ``ifo-bench leaderboard``;
- ``efficiency`` (docs/results.md): leaderboard/efficiency.csv (env steps and seconds to 0.9 of expert), made
  by ``ifo-bench leaderboard`` from the runs' learning curves;
- ``targets`` (docs/results.md): the state tasks' targets (docs/results.md), met or missed, from the record;
- ``targets_2_1`` (docs/results.md): reference agents 2.1's stricter targets (issue 29) on the same rows, and
  whether each task's rows ran with the shipped settings or older ones;
- ``per_seed`` (docs/results.md): GAIfO's and GAIL's score per seed at 10 demos;
- ``failure_modes`` (docs/results.md): the same runs split at a score of 0.8, with where their learning
  curves ended (D's scores, the policy's std, the best training score), from leaderboard/curves;
- ``variants`` (docs/results.md): each variant (gaifo-norm, gaifo-ppo, gail-ppo) at 10 demos against its base
  agent on the same seeds;
- ``figure4`` (docs/results.md): Figure 4 against the paper: the pixel-RL line, GAIfO, BCO and TCN on the pixel
  tasks at 10 demos and the campaign's targets, from the record and the diagnostics record;
- ``diagnostics`` (docs/results.md): leaderboard/diagnostics.csv (runs that are not leaderboard rows: the
  env-reward diagnostic, the ``long`` protocol), per agent, protocol, budget and task.
"""

from __future__ import annotations

import re
from pathlib import Path

import gymnasium as gym

import ifo_bench
from ifo_bench.demos import available_tasks, read_manifest
from ifo_bench.references import load_references

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
BOARD = ROOT / "leaderboard" / "leaderboard.csv"


def _finished_state_runs(n_demos: int | None = None):
    """The record's finished runs on the low-dim tasks (those at ``n_demos`` demos if given)."""
    from ifo_bench.record import read_record

    ok = read_record(BOARD).query("status == 'ok' and obs_type == 'state'")
    return ok if n_demos is None else ok[ok["n_demos"] == n_demos]


def _counted_cell(mean: float, std: float, seeds: int) -> str:
    """``mean ± std (n)`` over a cell's seeds; one seed has no spread to show: ``mean (1)``."""
    from ifo_bench.text import score_cell

    return f"{score_cell(mean, std, seeds)} ({seeds})"


def _seeds_cell(scores) -> str:
    """:func:`_counted_cell` of a cell's scores."""
    return _counted_cell(scores.mean(), scores.std(), len(scores))


def _per_seed(scores) -> str:
    """``0.97 / 0.68 / 0.93``: scores in the order given."""
    return " / ".join(f"{v:.2f}" for v in scores)


def _mean_std(refs: dict, kind: str) -> str:
    return f"{refs[kind]['mean']:,.1f} ± {refs[kind]['std']:,.1f}" if kind in refs else "not yet frozen"


def references_table() -> str:
    refs, shipped = load_references(), set(available_tasks())
    lines = [
        "| task | obs | action | episode | random return | expert return | demos (mean return) |",
        "|---|---:|---:|---|---:|---:|---:|",
    ]
    for task in ifo_bench.TASKS:
        env = gym.make(ifo_bench.get_env_id(task))
        r = refs.get(task, {})
        if task in shipped:
            m = read_manifest(task)
            demos = f"{m['episodes']} ({sum(m['returns']) / len(m['returns']):,.1f})"
        else:
            demos = "not yet shipped"
        lines.append(
            f"| {task} | {env.observation_space.shape[0]} | {env.action_space.shape[0]} | "
            f"≤ {env.spec.max_episode_steps} | {_mean_std(r, 'random')} | {_mean_std(r, 'expert')} | {demos} |"
        )
    lines.append("")
    lines.append(
        "Random and expert: 100 episodes each, `ifo-bench references compute --tasks T --which random|expert`; "
        "demos: `ifo-bench demos regenerate --tasks T --write` (50 episodes, seeds 10000-10049)."
    )
    return "\n".join(lines)


def leaderboard_table() -> str:
    path = README.parent / "leaderboard" / "leaderboard.md"
    if not path.exists():
        return "No rows yet."
    figure3 = README.parent / "leaderboard" / "figure3_state.png"
    paper = ("\n\nThe paper's Figure 3 (its four methods; random and expert are the lines at 0 and 1):"
             "\n\n![Figure 3](leaderboard/figure3_state.png)") if figure3.exists() else ""
    return (path.read_text().strip() + paper +
            "\n\nEvery agent on the board:\n\n![every agent, Figure 3 layout](leaderboard/scores_state.png)")


def efficiency_table() -> str:
    import pandas as pd

    path = README.parent / "leaderboard" / "efficiency.csv"
    if not path.exists():
        return "No learning curves yet."
    frame = pd.read_csv(path)
    tasks = [t for t in ifo_bench.TASKS if t in set(frame["task"])]
    lines = ["| agent | obs | demos | " + " | ".join(tasks) + " |", "|---|---|---:|" + "---:|" * len(tasks)]
    order = {"state": 0, "pixels": 1}
    for (_, agent, obs_type, n_demos), group in frame.assign(order=frame["obs_type"].map(order)).groupby(
            ["order", "agent", "obs_type", "n_demos"]):
        cells = []
        for task in tasks:
            hit = group[group["task"] == task]
            if not len(hit):
                cells.append("-")
                continue
            r = hit.iloc[0]
            cells.append(f"{r.reached}/{r.runs}" + (f": {r.median_env_steps / 1e3:,.0f}k steps, "
                                                     f"{r.median_wall_time_s:,.0f} s" if r.reached else ""))
        lines.append(f"| {agent} | {obs_type} | {n_demos} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n\n![learning curves](../leaderboard/learning_curves.png)"


def diagnostics_table() -> str:
    import pandas as pd

    from ifo_bench.leaderboard import mean_std_cell
    from ifo_bench.record import diagnostics_record
    from ifo_bench.results import read_results

    path = diagnostics_record(BOARD)
    if not path.exists():
        return "No diagnostic runs yet."
    ok = read_results(path).query("status == 'ok'")
    lines = ["| agent | version | protocol | budget | task | demos | per seed | mean ± std |",
             "|---|---|---|---:|---|---:|---|---:|"]
    keys = ["agent", "agent_version", "protocol", "budget", "task", "n_demos"]
    for (agent, version, protocol, budget, task, n_demos), group in ok.groupby(keys):
        scores = group.sort_values("seed")["normalized_score"]
        cell = mean_std_cell(pd.Series({"mean": scores.mean(), "std": scores.std(), "seeds": len(scores)}))
        lines.append(f"| {agent} | {version} | {protocol} | {int(budget) / 1e6:g}M | {task} | {n_demos} | "
                     f"{_per_seed(scores)} | {cell} |")
    return "\n".join(lines)


def _verdict(ok: bool | None) -> str:
    """A target's cell: ``met``, ``**missed**`` or ``not run`` (``None``)."""
    return "not run" if ok is None else ("met" if ok else "**missed**")


def _state_cells():
    """``cell(agent, task, n_demos)``: the mean over the record's finished low-dim runs and its
    ``mean ± std (seeds)`` text (``None, "not run"`` where the record has none)."""
    ok = _finished_state_runs()
    cells = ok.groupby(["agent", "task", "n_demos"])["normalized_score"].agg(["mean", "std", "count"])

    def cell(agent: str, task: str, n_demos: int) -> tuple[float | None, str]:
        if (agent, task, n_demos) not in cells.index:
            return None, "not run"
        r = cells.loc[(agent, task, n_demos)]
        return r["mean"], _counted_cell(r["mean"], r["std"], int(r["count"]))

    return cell


def _axis(cell, task: str) -> tuple[list[float | None], str]:
    """GAIfO's means at 1, 5 and 25 demos on ``task`` and their ``a / b / c`` text."""
    means = [cell("gaifo", task, n)[0] for n in (1, 5, 25)]
    return means, " / ".join("-" if m is None else f"{m:.2f}" for m in means)


def targets_table() -> str:
    """The targets on the state tasks, from the record: GAIfO >= 0.9 (mean over the
    seeds at 10 demos) and within 0.1 of GAIL, GAIL >= 0.9, GAIfO >= 0.8 at 1, 5 and 25 demos,
    BCO and TCN below GAIfO."""
    cell = _state_cells()
    lines = ["| task | GAIfO, 10 demos (seeds) | GAIL, 10 demos | GAIfO ≥ 0.9 | GAIL ≥ 0.9 | GAIfO within 0.1 of GAIL "
             "| GAIfO at 1 / 5 / 25 demos | GAIfO ≥ 0.8 at 1, 5, 25 | BCO, TCN below GAIfO |",
             "|---|---|---|---|---|---|---|---|---|"]
    for task in ifo_bench.TASKS:
        gaifo, gaifo_text = cell("gaifo", task, 10)
        gail, gail_text = cell("gail", task, 10)
        axis, axis_text = _axis(cell, task)
        axis_ok = None if None in axis else all(m >= 0.8 for m in axis)
        below = [cell(a, task, 10)[0] for a in ("bco", "tcn")]
        below_ok = None if gaifo is None or None in below else all(b < gaifo for b in below)
        lines.append(
            f"| {task} | {gaifo_text} | {gail_text} | {_verdict(None if gaifo is None else gaifo >= 0.9)} | "
            f"{_verdict(None if gail is None else gail >= 0.9)} | "
            f"{_verdict(None if None in (gaifo, gail) else gaifo >= gail - 0.1)} | "
            f"{axis_text} | {_verdict(axis_ok)} | "
            f"{_verdict(below_ok)}{'' if None in below else ' (' + ', '.join(f'{b:.2f}' for b in below) + ')'} |"
        )
    return (
        "\n".join(lines)
        + "\n\nMade by `python scripts/update_readme.py` from `leaderboard/leaderboard.csv`: "
        "means over every seed on the board (the count in brackets)."
    )


def _settings_kind(agent: str, task: str) -> str:
    """Whether the record's low-dim rows of ``agent`` on ``task`` ran with the settings that
    agents/configs ships (``shipped``), with other ones (``older``: rows from before the
    settings changed, or from before rows recorded a settings hash) or both (``mixed``)."""
    from ifo_bench.agent import resolve_agent
    from ifo_bench.identity import settings_sha256

    runs = _finished_state_runs()
    hashes = runs.loc[(runs["agent"] == agent) & (runs["task"] == task), "settings_sha256"].fillna("")
    if hashes.empty:
        return "not run"
    shipped = hashes == settings_sha256(resolve_agent(agent).settings(ifo_bench.get_env_id(task)))
    return "shipped" if shipped.all() else ("older" if not shipped.any() else f"mixed ({shipped.sum()} shipped)")


def targets_2_1_table() -> str:
    """Reference agents 2.1's targets on the state tasks (issue 29), from the record: GAIfO >= 0.9
    at 10 demos with at most one seed below 0.8, GAIL >= 0.9, GAIfO within 0.05 of GAIL, GAIfO
    >= 0.85 at 1, 5 and 25 demos; and which settings the rows ran with."""
    cell, runs = _state_cells(), _finished_state_runs(n_demos=10)
    lines = ["| task | GAIfO / GAIL settings | GAIfO, 10 demos (seeds) | GAIfO seeds below 0.8 | GAIL, 10 demos "
             "| GAIfO ≥ 0.9, ≤ 1 seed below 0.8 | GAIL ≥ 0.9 | GAIfO within 0.05 of GAIL | GAIfO at 1 / 5 / 25 demos "
             "| GAIfO ≥ 0.85 at 1, 5, 25 |",
             "|---|---|---|---:|---|---|---|---|---|---|"]
    for task in ifo_bench.TASKS:
        gaifo, gaifo_text = cell("gaifo", task, 10)
        gail, gail_text = cell("gail", task, 10)
        scores = runs.loc[(runs["agent"] == "gaifo") & (runs["task"] == task), "normalized_score"]
        below = int((scores < 0.8).sum())
        axis, axis_text = _axis(cell, task)
        lines.append(
            f"| {task} | {_settings_kind('gaifo', task)} / {_settings_kind('gail', task)} | {gaifo_text} | "
            f"{below if gaifo is not None else '-'} | {gail_text} | "
            f"{_verdict(None if gaifo is None else gaifo >= 0.9 and below <= 1)} | "
            f"{_verdict(None if gail is None else gail >= 0.9)} | "
            f"{_verdict(None if None in (gaifo, gail) else gaifo >= gail - 0.05)} | "
            f"{axis_text} | {_verdict(None if None in axis else all(m >= 0.85 for m in axis))} |"
        )
    return (
        "\n".join(lines)
        + "\n\nMade by `python scripts/update_readme.py` from `leaderboard/leaderboard.csv`, as the table above; "
        "settings: `shipped` where a task's rows ran with the settings of `agents/configs` (2.1's), `older` where "
        "they are 2.0's (their re-runs are queued: scripts/figure4_queue.txt for the pendulums, "
        "scripts/rerun_queue_walkers_2.1.txt for the walkers)."
    )


def per_seed_table() -> str:
    """GAIfO's and GAIL's score of every seed at 10 demos on the state tasks, from the record."""
    ok = _finished_state_runs(n_demos=10)
    lines = ["| task | agent | seeds 0-2 | seeds 3-9 | mean ± std |", "|---|---|---|---|---:|"]
    for task in ifo_bench.TASKS:
        for agent in ("gaifo", "gail"):
            runs = ok[(ok["task"] == task) & (ok["agent"] == agent)].sort_values("seed")
            if runs.empty:
                continue
            part = [_per_seed(runs[cut]["normalized_score"]) or "not run"
                    for cut in (runs["seed"] < 3, runs["seed"] >= 3)]
            scores = runs["normalized_score"]
            lines.append(f"| {task} | {agent} | {part[0]} | {part[1]} | {_seeds_cell(scores)} |")
    return "\n".join(lines)


def failure_modes_table() -> str:
    """GAIfO's and GAIL's runs at 10 demos on the state tasks, split at a score of 0.8: what
    their learning curves show at the end of training (the last 10% of the curve's points)."""
    import numpy as np

    from ifo_bench.curves import late_means, read_curves, smoothed_train_score
    from ifo_bench.record import board_curves_dir

    runs = _finished_state_runs(n_demos=10).query("agent in ('gaifo', 'gail')")
    curves = read_curves(BOARD, board_curves_dir(BOARD))
    if runs.empty or curves.empty:
        return "No GAIfO or GAIL runs at 10 demos yet."
    columns = ["d_imitator_before", "d_expert_before", "policy_std"]
    keys = ["agent", "protocol", "task", "seed"]
    ends = {key: {**late_means(curve, columns),
                  "best": smoothed_train_score(curve).max()}
            for key, curve in curves[curves["n_demos"] == 10].groupby(keys)}
    lines = [
        "| task | agent | final score | seeds | mean score | D on imitator / expert | policy std "
        "| best training score |",
        "|---|---|---|---:|---:|---|---:|---:|",
    ]
    for task in ifo_bench.TASKS:
        for agent in ("gaifo", "gail"):
            mine = runs[(runs["task"] == task) & (runs["agent"] == agent)]
            for label, group in (("≥ 0.8", mine[mine["normalized_score"] >= 0.8]),
                                 ("< 0.8", mine[mine["normalized_score"] < 0.8])):
                if group.empty:
                    continue
                end = [ends[key] for key in group[keys].itertuples(index=False, name=None) if key in ends]
                mean = {c: np.mean([e[c] for e in end]) for c in columns + ["best"]}
                lines.append(f"| {task} | {agent} | {label} | {len(group)} | {group['normalized_score'].mean():.2f} | "
                             f"{mean['d_imitator_before']:.2f} / {mean['d_expert_before']:.2f} | "
                             f"{mean['policy_std']:.2f} | {mean['best']:.2f} |")
    return "\n".join(lines)


#: Each variant of a reference agent and the agent whose options it changes.
VARIANT_BASES = {"gaifo-norm": "gaifo", "gaifo-ppo": "gaifo", "gail-ppo": "gail"}


def variants_table() -> str:
    """Each variant at 10 demos against its base agent on the same seeds, from the record."""
    ok = _finished_state_runs(n_demos=10)
    lines = ["| task | variant | per seed | mean | its base on the same seeds | difference |",
             "|---|---|---|---:|---:|---:|"]
    for task in ifo_bench.TASKS:
        scores = {agent: runs.set_index("seed")["normalized_score"].sort_index()
                  for agent, runs in ok[ok["task"] == task].groupby("agent")}
        for variant, base in VARIANT_BASES.items():
            if variant not in scores:
                continue
            mine = scores[variant]
            theirs = scores.get(base, mine.iloc[:0])  # no base rows: an empty series
            both = mine.index.intersection(theirs.index)
            comparison = ("not run |  - |" if both.empty else
                          f"{base} {theirs[both].mean():.2f} (seeds {', '.join(map(str, both))}) | "
                          f"{mine[both].mean() - theirs[both].mean():+.2f} |")
            lines.append(f"| {task} | {variant} | {_per_seed(mine)} | {mine.mean():.2f} | {comparison}")
    return "\n".join(lines)


def figure4_table() -> str:
    """Figure 4 against the paper (the campaign's targets), from the record: per pixel task, the
    pixel-RL line (TRPO on frames with the task's reward: the diagnostics record's newest
    ``rl-env-reward`` on the ``pixels`` protocol) and GAIfO, BCO and TCN at 10 demos."""
    from ifo_bench.leaderboard import REFERENCE_LINE_AGENT
    from ifo_bench.record import diagnostics_record, read_record
    from ifo_bench.results import read_results

    board = read_record(BOARD).query("status == 'ok' and obs_type == 'pixels' and n_demos == 10")
    line = read_results(diagnostics_record(BOARD)).query(
        f"status == 'ok' and obs_type == 'pixels' and agent == '{REFERENCE_LINE_AGENT}' and protocol == 'pixels'")
    if not line.empty:
        newest = max(line["agent_version"], key=lambda v: [int(p) if p.isdigit() else p for p in v.split(".")])
        line = line[line["agent_version"] == newest]

    def cell(rows, task):
        scores = rows[rows["task"] == task].sort_values("seed")["normalized_score"]
        if scores.empty:
            return None, None, "not run"
        std = float(scores.std()) if len(scores) > 1 else 0.0
        return float(scores.mean()), std, f"{_seeds_cell(scores)}: {_per_seed(scores)}"

    lines = ["| task | pixel-RL line (seeds) | GAIfO, 10 demos | BCO | TCN | line ≥ 0.3 | GAIfO ≥ line − std "
             "| GAIfO above BCO and TCN |", "|---|---|---|---|---|---|---|---|"]
    for task in ifo_bench.TASKS:
        rl, rl_std, rl_text = cell(line, task)
        gaifo, _, gaifo_text = cell(board[board["agent"] == "gaifo"], task)
        below = [cell(board[board["agent"] == agent], task) for agent in ("bco", "tcn")]
        above_ok = None if gaifo is None or any(b[0] is None for b in below) else all(gaifo > b[0] for b in below)
        lines.append(f"| {task} | {rl_text} | {gaifo_text} | {below[0][2]} | {below[1][2]} | "
                     f"{_verdict(None if rl is None else rl >= 0.3)} | "
                     f"{_verdict(None if None in (rl, gaifo) else gaifo >= rl - rl_std)} | {_verdict(above_ok)} |")
    return (
        "\n".join(lines) + "\n\nMade by `python scripts/update_readme.py` from `leaderboard/leaderboard.csv` (GAIfO, "
        "BCO, TCN on the `pixels` protocol) and `leaderboard/diagnostics.csv` (the line): mean ± std (seeds): per "
        "seed. The figure: `leaderboard/figure4_pixels.png` (`ifo-bench leaderboard`)."
    )


#: Which page holds which generated block.
BLOCKS = {
    README: (("leaderboard", leaderboard_table),),
    ROOT / "docs" / "experts-and-demos.md": (("references", references_table),),
    ROOT / "docs" / "results.md": (
        ("targets", targets_table),
        ("targets_2_1", targets_2_1_table),
        ("per_seed", per_seed_table),
        ("failure_modes", failure_modes_table),
        ("variants", variants_table),
        ("efficiency", efficiency_table),
        ("diagnostics", diagnostics_table),
        ("figure4", figure4_table),
    ),
}


def regenerated(page: Path, blocks) -> str:
    """``page``'s text with each generated block made again from the record."""
    text = page.read_text()
    for name, make in blocks:
        pattern = re.compile(rf"(<!-- {name} -->\n)(?:.*?\n)?(<!-- /{name} -->)", re.S)
        if not pattern.search(text):
            shown = page.relative_to(ROOT) if page.is_relative_to(ROOT) else page
            raise SystemExit(f"{shown} has no <!-- {name} --> ... <!-- /{name} --> block")
        text = pattern.sub(lambda m, make=make: m.group(1) + make() + "\n" + m.group(2), text)
    return text


def main() -> None:
    for page, blocks in BLOCKS.items():
        page.write_text(regenerated(page, blocks))


if __name__ == "__main__":
    main()
