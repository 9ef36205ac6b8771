"""The leaderboard's renderings: its tables (terminal, Markdown, CSV), plots and web page, made
from the record (:mod:`ifo_bench.record`: reading, checking and merging it)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd
from rich.table import Table

from ifo_bench.aggregate import across_tasks, improvement_table, per_task, performance_profiles
from ifo_bench.curves import efficiency, read_curves
from ifo_bench.envs.registration import TASKS
from ifo_bench.fileio import atomic_write_bytes
from ifo_bench.identity import equivalences_path, identity_table, read_equivalences
from ifo_bench.leaderboard_html import render_html
from ifo_bench.protocol import PROTOCOLS
from ifo_bench.record import board_curves_dir, diagnostics_record
from ifo_bench.results import read_results
from ifo_bench.text import demos_text, score_cell

EFFICIENCY_THRESHOLD = 0.9  # the "0.9 of expert"
#: The methods of the paper's Figure 3, in its order (random and expert are its 0 and 1 lines).
PAPER_AGENTS = ("tcn", "bco", "gail", "gaifo")
#: What the plots of a board of more than MAX_PLOTTED agents show unless asked for others: the
#: paper's methods, the named variants that ship with them and the reference agents random and
#: expert, so that a board of any number of agents keeps readable plots.
PLOT_AGENTS = PAPER_AGENTS + ("bco-alpha", "gaifo-ppo", "gaifo-norm", "gail-ppo", "random", "expert")
MAX_PLOTTED = 12  # bars per demo count that a task panel still shows legibly


def plotted_agents(frame: pd.DataFrame, requested: list[str] | None = None) -> set[str]:
    """The agents the plots show: the paper's four plus ``requested``; by default every agent
    of a board of at most :data:`MAX_PLOTTED`, else :data:`PLOT_AGENTS`."""
    if requested is not None:
        return set(PAPER_AGENTS) | set(requested)
    agents = set(frame["agent"])
    return agents if len(agents) <= MAX_PLOTTED else set(PLOT_AGENTS)


def cell_grids(stats: pd.DataFrame, cell: Callable[[dict], str]) -> list[tuple[str, int, pd.DataFrame]]:
    """Per observation type and demo count: ``(obs_type, n_demos, grid)`` where ``grid`` is
    agents (sorted) × every task (in :data:`TASKS` order: a task that no agent has run yet
    stays in view as a column of ``"-"``) of ``cell(stats row)`` strings, ``"-"`` where an
    agent has no run of a task."""
    grids = []
    for (obs_type, n_demos), group in stats.groupby(["obs_type", "n_demos"]):
        tasks = list(TASKS)
        cells = group.assign(cell=[cell(row) for row in group.to_dict("records")])
        grid = cells.pivot(index="agent", columns="task", values="cell").reindex(columns=tasks)
        grid = grid.astype(object).fillna("-")  # a task no agent has run is a float column of NaN
        grids.append((obs_type, n_demos, grid.sort_index()))
    return grids


def rich_tables(frame: pd.DataFrame, stats: pd.DataFrame | None = None, agg: pd.DataFrame | None = None) -> list[Table]:
    """The paper's layout: agents × tasks, one table per observation type and demo count,
    with the across-task IQM [95% CI] as in the Markdown tables (``stats``, ``agg``:
    :func:`per_task` and :func:`across_tasks` of ``frame``, where the caller has them)."""
    stats = per_task(frame) if stats is None else stats
    agg = across_tasks(frame) if agg is None else agg
    iqms = {(a["agent"], a["obs_type"], a["n_demos"]): a for a in agg.to_dict("records")}
    tables = []
    for obs_type, n_demos, grid in cell_grids(stats, mean_std_cell):
        table = Table(
            title=f"normalized score ({obs_type}, {demos_text(n_demos)}): mean ± std over seeds; IQM across tasks"
        )
        table.add_column("agent", no_wrap=True)
        for task in grid.columns:
            table.add_column(task, justify="right", no_wrap=True)
        table.add_column("IQM [95% CI]", justify="right", no_wrap=True)
        for agent, cells in zip(grid.index, grid.itertuples(index=False), strict=True):
            table.add_row(agent, *cells, iqm_cell(iqms[(agent, obs_type, n_demos)], len(grid.columns)))
        tables.append(table)
    return tables


def iqm_cell(aggregate: pd.Series | dict, n_tasks: int) -> str:
    """``IQM [low, high]`` of one agent across tasks; says how many tasks it covers when
    it lacks some (its IQM is then not comparable with the others')."""
    covered = "" if aggregate["tasks"] == n_tasks else f" ({aggregate['tasks']} of {n_tasks} tasks)"
    return f"{aggregate['iqm']:.2f} [{aggregate['ci_low']:.2f}, {aggregate['ci_high']:.2f}]{covered}"


def mean_std_cell(stats: pd.Series | dict) -> str:
    """``mean ± std`` over seeds; a single seed has no spread, so it says so instead."""
    cell = score_cell(stats["mean"], stats["std"], stats["seeds"])
    return f"{cell} (1 seed)" if stats["seeds"] == 1 else cell


def markdown_table(frame: pd.DataFrame, stats: pd.DataFrame | None = None, agg: pd.DataFrame | None = None) -> str:
    """Agents × tasks per demo count, plus the across-task IQM [95% CI], as Markdown
    (``stats``, ``agg``: :func:`per_task` and :func:`across_tasks` of ``frame``, if computed)."""
    stats = per_task(frame) if stats is None else stats
    agg = across_tasks(frame) if agg is None else agg
    iqms = {(a["agent"], a["obs_type"], a["n_demos"]): a for a in agg.to_dict("records")}
    lines = []
    for obs_type, n_demos, grid in cell_grids(stats, mean_std_cell):
        tasks = list(grid.columns)
        lines.append(
            f"**{obs_type}, {demos_text(n_demos)}** (normalized score, mean ± std over seeds; "
            "IQM across tasks with 95% CI)\n"
        )
        lines.append("| agent | " + " | ".join(tasks) + " | IQM [95% CI] |")
        lines.append("|---|" + "---:|" * (len(tasks) + 1))
        for agent, cells in zip(grid.index, grid.itertuples(index=False), strict=True):
            lines.append(
                f"| {agent} | " + " | ".join([*cells, iqm_cell(iqms[(agent, obs_type, n_demos)], len(tasks))]) + " |"
            )
        lines.append("")
    return "\n".join(lines)


#: The paper's figure of each observation type: Figure 3 (low-dim states), Figure 4 (pixels).
PAPER_FIGURES = {"state": "figure3", "pixels": "figure4"}
REFERENCE_LINE_LABEL = "RL on the true reward"
#: The agent whose runs draw that line: the reference agents' TRPO core on the task's own
#: reward (its PPO option, ``rl-env-reward-ppo``, is a diagnostic, not the paper's line).
REFERENCE_LINE_AGENT = "rl-env-reward"


def _version_key(version: str) -> tuple:
    """``"2.0"`` < ``"2.1"`` < ``"10.0"``: numeric parts compare as numbers."""
    return tuple((0, int(part), "") if part.isdigit() else (1, 0, part) for part in str(version).split("."))


def reference_lines(diagnostics: pd.DataFrame) -> dict[tuple[str, str], float]:
    """``(obs_type, task) -> mean normalized score`` of the runs that learned from the
    task's own reward (``uses_env_reward``: the paper's "TRPO on visual states" line of its
    Figure 4), at each task's budget of the leaderboard protocols: the runs of
    :data:`REFERENCE_LINE_AGENT` at its newest version on that task, so that a line never
    averages versions (or agents)."""
    ok = diagnostics[(diagnostics["status"] == "ok") & diagnostics["uses_env_reward"]
                     & (diagnostics["agent"] == REFERENCE_LINE_AGENT)]
    ok = ok[ok["protocol"].isin([name for name, p in PROTOCOLS.items() if p.on_leaderboard])]
    ok = ok.assign(agent_version=ok["agent_version"].astype(str))
    lines = {}
    for key, group in ok.groupby(["obs_type", "task"]):
        newest = max(group["agent_version"], key=_version_key)
        lines[key] = float(group[group["agent_version"] == newest]["normalized_score"].mean())
    return lines


def plot(frame: pd.DataFrame, directory: Path, stats: pd.DataFrame | None = None,
         agg: pd.DataFrame | None = None, agents: list[str] | None = None) -> list[Path]:
    """Normalized score against demo count per task (the paper's Figures 3 and 4: bars with
    std error bars): the plotted agents (``scores_<obs>.png``) and the paper's methods alone
    (``figure3_state.png``, ``figure4_pixels.png``, its layout: random and expert are the
    lines at 0 and 1; on pixels also the RL-on-the-true-reward line of
    :func:`reference_lines`, from ``diagnostics.csv`` beside the record); and the
    across-task IQM with 95% CIs of the plotted agents. ``agents``: which to plot besides the
    paper's four (default: see :func:`plotted_agents`). Returns the written files."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    stats = per_task(frame) if stats is None else stats
    agg = across_tasks(frame) if agg is None else agg
    shown = plotted_agents(frame, agents)
    stats, agg = stats[stats["agent"].isin(shown)], agg[agg["agent"].isin(shown)]
    written = []
    diagnostics_path = diagnostics_record(Path(directory) / "leaderboard.csv")
    lines = reference_lines(read_results(diagnostics_path)) if diagnostics_path.exists() else {}
    for obs_type, group in stats.groupby("obs_type"):
        plotted = sorted(group["agent"].unique())
        colors = {agent: _agent_color(k) for k, agent in enumerate(plotted)}  # one colour per agent in both plots
        task_lines = {task: score for (obs, task), score in lines.items() if obs == obs_type}
        written.append(_score_bars(group, plotted, colors, Path(directory) / f"scores_{obs_type}.png", task_lines))
        paper = [a for a in PAPER_AGENTS if a in colors]
        if paper:
            written.append(_score_bars(group[group["agent"].isin(paper)], paper, colors,
                                       Path(directory) / f"{PAPER_FIGURES[obs_type]}_{obs_type}.png", task_lines))
    if not agg.empty:
        fig, ax = plt.subplots(figsize=(6, 0.5 + 0.35 * len(agg)))
        labels = [f"{r.agent} ({r.obs_type}, {demos_text(r.n_demos)})" for r in agg.itertuples()]
        ax.errorbar(agg["iqm"], np.arange(len(agg)), xerr=[agg["iqm"] - agg["ci_low"], agg["ci_high"] - agg["iqm"]],
                    fmt="o", capsize=3)
        ax.set_yticks(np.arange(len(agg)), labels)
        ax.set_xlabel("IQM of normalized score across tasks (95% stratified-bootstrap CI)")
        ax.axvline(1.0, color="k", lw=0.8)
        ax.axvline(0.0, color="k", lw=0.5, ls=":")
        fig.tight_layout()
        written.append(_save(fig, Path(directory) / "iqm.png"))
        plt.close(fig)
    return written


def plot_profiles(profiles: pd.DataFrame, directory: Path) -> list[Path]:
    """Performance profiles (rliable's recommended view beside the IQM): per observation type,
    the fraction of runs scoring above each τ, for each agent at the quick protocol's demo count
    (band: 95% interval); ``profiles_<obs>.png``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    quick = PROTOCOLS["quick"].demo_counts[0]
    for obs_type, group in profiles[profiles["n_demos"] == quick].groupby("obs_type"):
        fig, ax = plt.subplots(figsize=(6, 4))
        for k, (agent, curve) in enumerate(group.groupby("agent")):
            ax.plot(curve["tau"], curve["fraction"], color=_agent_color(k), label=f"{agent} ({curve['tasks'].iloc[0]} "
                                                                                   "tasks)")
            ax.fill_between(curve["tau"], curve["ci_low"], curve["ci_high"], color=_agent_color(k), alpha=0.15)
        ax.set_xlabel("normalized score τ (random 0, expert 1)")
        ax.set_ylabel("fraction of runs with score > τ")
        ax.set_title(f"performance profiles ({obs_type}, {demos_text(quick)})")
        ax.axvline(1.0, color="k", lw=0.8)
        ax.legend(fontsize=7)
        fig.tight_layout()
        written.append(_save(fig, Path(directory) / f"profiles_{obs_type}.png"))
        plt.close(fig)
    return written


def plot_improvement(table: pd.DataFrame, path: Path) -> Path | None:
    """P(X > Y) with 95% intervals of each pair of the paper's methods (X before Y in
    PAPER_AGENTS' reverse order, so GAIfO's comparisons come first), per observation type at
    the quick protocol's demo count; 0.5: neither is better."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rank = {agent: k for k, agent in enumerate(reversed(PAPER_AGENTS))}
    pairs = table[(table["n_demos"] == PROTOCOLS["quick"].demo_counts[0]) & table["agent"].isin(rank)
                  & table["other"].isin(rank)]
    pairs = pairs[pairs["agent"].map(rank) < pairs["other"].map(rank)]
    if pairs.empty:
        return None
    pairs = pairs.assign(order=pairs["agent"].map(rank) * 10 + pairs["other"].map(rank)).sort_values(
        ["obs_type", "order"], ascending=[False, True])
    fig, ax = plt.subplots(figsize=(6, 0.6 + 0.35 * len(pairs)))
    y = np.arange(len(pairs))
    ax.errorbar(pairs["probability"], y, xerr=[pairs["probability"] - pairs["ci_low"],
                                               pairs["ci_high"] - pairs["probability"]], fmt="o", capsize=3)
    ax.set_yticks(y, [f"P({r.agent} > {r.other}), {r.obs_type}, {r.tasks} tasks" for r in pairs.itertuples()])
    ax.axvline(0.5, color="k", lw=0.8, ls=":")
    ax.set_xlim(0, 1)
    ax.set_xlabel("probability of improvement (95% stratified-bootstrap CI)")
    ax.invert_yaxis()
    fig.tight_layout()
    saved = _save(fig, path)
    plt.close(fig)
    return saved


def _score_bars(stats: pd.DataFrame, agents: list[str], colors: dict, path: Path,
                lines: dict[str, float] | None = None) -> Path:
    """One panel per task: per demo count, a bar per agent (mean over seeds, std error bar);
    ``lines``: per task, a score drawn as a dotted line (the paper's RL reference)."""
    import matplotlib.pyplot as plt

    tasks = [t for t in TASKS if t in set(stats["task"])]
    fig, axes = plt.subplots(1, len(tasks), figsize=(4 * len(tasks), 3.4), squeeze=False)
    for ax, task in zip(axes[0], tasks, strict=True):
        rows = stats[stats["task"] == task]
        counts = sorted(rows["n_demos"].unique())
        width = 0.8 / len(agents)
        for k, agent in enumerate(agents):
            sub = rows[rows["agent"] == agent].set_index("n_demos").reindex(counts)
            x = np.arange(len(counts)) + (k - (len(agents) - 1) / 2) * width
            ax.bar(x, sub["mean"], width, yerr=sub["std"], capsize=2, label=agent, color=colors[agent])
        ax.set_xticks(np.arange(len(counts)), [str(c) for c in counts])
        if lines and task in lines:
            ax.axhline(lines[task], color="k", lw=1.2, ls=(0, (1, 1.5)), label=REFERENCE_LINE_LABEL)
        _mark_panel(ax, task, "number of demonstrated trajectories")
    return _save_panels(fig, axes, "normalized score", path)


def _mark_panel(ax, task: str, xlabel: str) -> None:
    """A task panel's title, x label, and the expert (1) and random (0) lines."""
    ax.set_title(task)
    ax.set_xlabel(xlabel)
    ax.axhline(1.0, color="k", lw=0.8)
    ax.axhline(0.0, color="k", lw=0.5, ls=":")


def _save_panels(fig, axes, ylabel: str, path: Path) -> Path:
    import matplotlib.pyplot as plt

    axes[0][0].set_ylabel(ylabel)
    # beside the last panel, not over it: with a dozen agents a legend inside hides bars
    axes[0][-1].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
    fig.tight_layout()
    path = _save(fig, path)
    plt.close(fig)
    return path


def _agent_color(k: int):
    """Twenty distinct colours (tab20: its ten strong shades first, then the light ones),
    so that more than ten agents still get a colour each."""
    import matplotlib.pyplot as plt

    return plt.get_cmap("tab20")((2 * k) % 20 + (2 * k) // 20 % 2)


def _save(fig, path: Path) -> Path:
    import io

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110, metadata={"Software": None})
    atomic_write_bytes(path, buffer.getvalue())
    return path


def plot_learning_curves(curves: pd.DataFrame, path: Path) -> Path:
    """Training score against env steps, per task of ``curves`` (mean over seeds, band: min to
    max), for the quick protocol's demo count where there are such runs (one line per agent
    stays readable; efficiency.csv has every demo count and the pixel runs)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    quick_counts = set(PROTOCOLS["quick"].demo_counts)
    if curves["n_demos"].isin(quick_counts).any():
        curves = curves[curves["n_demos"].isin(quick_counts)]
    tasks = [t for t in TASKS if t in set(curves["task"])]
    fig, axes = plt.subplots(1, len(tasks), figsize=(4 * len(tasks), 3.4), squeeze=False)
    for ax, task in zip(axes[0], tasks, strict=True):
        for (agent, n_demos), group in curves[curves["task"] == task].groupby(["agent", "n_demos"]):
            grid = np.linspace(0, group["env_steps"].max(), 60)
            runs = [np.interp(grid, run["env_steps"], run["train_score"].ffill().fillna(0.0))
                    for _, run in group.groupby(["protocol", "seed"]) if run["train_score"].notna().any()]
            if not runs:
                continue
            stacked = np.array(runs)
            ax.plot(grid, stacked.mean(0), label=f"{agent} ({demos_text(n_demos)})")
            ax.fill_between(grid, stacked.min(0), stacked.max(0), alpha=0.2)
        _mark_panel(ax, task, "env steps")
        ax.ticklabel_format(axis="x", style="sci", scilimits=(0, 0))  # 100000200000... ran together
        ax.axhline(EFFICIENCY_THRESHOLD, color="k", lw=0.5, ls="--")
    return _save_panels(fig, axes, "normalized score of training episodes", path)


def write_outputs(frame: pd.DataFrame, directory: Path,
                  plot_agents: list[str] | None = None) -> list[Path]:
    """The aggregate tables (CSV and Markdown), the plots and the web page ``index.html``,
    next to the record; with the runs' learning curves (``curves/``), the sample-efficiency
    table and plot too.
    ``plot_agents``: the agents the plots show besides the paper's (see :func:`plot`)."""
    directory = Path(directory)
    written = []
    curves = read_curves(directory / "leaderboard.csv", board_curves_dir(directory / "leaderboard.csv"))
    if "train_score" in curves:
        eff_path = directory / "efficiency.csv"
        atomic_write_bytes(eff_path, efficiency(curves, EFFICIENCY_THRESHOLD).to_csv(index=False).encode())
        written.append(eff_path)
        # low-dim runs only: pixel runs have other observations and twice the budget
        shown = curves[curves["agent"].isin(plotted_agents(frame, plot_agents)) & (curves["obs_type"] == "state")]
        if not shown.empty:
            written.append(plot_learning_curves(shown, directory / "learning_curves.png"))
    stats, agg = per_task(frame), across_tasks(frame)  # once: every table and plot reads them
    agg_path = directory / "aggregate.csv"
    atomic_write_bytes(agg_path, agg.to_csv(index=False).encode())
    per_task_path = directory / "per_task.csv"
    atomic_write_bytes(per_task_path, stats.to_csv(index=False).encode())
    profiles, improvement = performance_profiles(frame), improvement_table(frame)
    for name, table in (("profiles.csv", profiles), ("improvement.csv", improvement)):
        atomic_write_bytes(directory / name, table.to_csv(index=False).encode())
        written.append(directory / name)
    shown_profiles = profiles[profiles["agent"].isin(plotted_agents(frame, plot_agents))]
    written += plot_profiles(shown_profiles, directory)
    improvement_plot = plot_improvement(improvement, directory / "improvement.png")
    written += [improvement_plot] if improvement_plot is not None else []
    md_path = directory / "leaderboard.md"
    atomic_write_bytes(md_path, markdown_table(frame, stats, agg).encode())
    identities_path = directory / "identities.csv"  # which computation each agent's rows of each task are
    equivalences = read_equivalences(equivalences_path(directory / "leaderboard.csv"))
    atomic_write_bytes(identities_path, identity_table(frame, equivalences).to_csv(index=False).encode())
    written += [agg_path, per_task_path, md_path, identities_path]
    written += plot(frame, directory, stats, agg, plot_agents)
    html_path = directory / "index.html"
    atomic_write_bytes(html_path, render_html(frame, stats, agg, directory).encode())
    written.append(html_path)
    return written
