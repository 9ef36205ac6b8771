"""What ``ifo-bench evaluate`` shows: a sweep's progress while it runs, and its summary table
next to the agent's scores on the checkout's leaderboard. The command's logic is in
:mod:`ifo_bench.cli`; this module only presents."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from ifo_bench.aggregate import per_task
from ifo_bench.scoring import normalized_score
from ifo_bench.text import plural, score_cell


class RunProgress:
    """What a sweep shows while it runs. In a terminal (rich): a bar per running run (env
    steps against the budget, the latest training score, elapsed and estimated time left)
    under one for the sweep (runs done, failed, left). Elsewhere (CI, logs): a line per run
    each time it passes another tenth of its budget, and a line per finished run."""

    def __init__(self, console: Console, protocol, total: int):
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

        self.console, self.protocol, self.total = console, protocol, total
        self.done = self.failed = 0
        self.live = console.is_terminal
        self.bars = Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.fields[detail]}"),
                             TimeElapsedColumn(), TimeRemainingColumn(), console=console, disable=not self.live)
        self.sweep_bar = self.bars.add_task(self._sweep_text(), total=max(total, 1), detail="")
        self.runs: dict = {}  # (env_id, n_demos, seed) -> bar id, or the last tenth printed

    def __enter__(self):
        self.bars.__enter__()
        return self

    def __exit__(self, *exc):
        return self.bars.__exit__(*exc)

    def _sweep_text(self) -> str:
        return f"runs: {self.done} done, {self.failed} failed, {self.total - self.done - self.failed} left"

    def point(self, run: tuple, point: dict) -> None:
        env_id, n_demos, seed = run
        budget = self.protocol.budget(env_id)
        score = point.get("train_return")
        detail = f"{int(point['env_steps']):,}/{budget:,} steps"
        if score is not None and np.isfinite(score):
            detail += f", training score {float(normalized_score(env_id, score)):.2f}"
        if self.live:
            if run not in self.runs:
                self.runs[run] = self.bars.add_task(f"{env_id} demos={n_demos} seed={seed}", total=budget, detail="")
            self.bars.update(self.runs[run], completed=point["env_steps"], detail=detail)
            return
        tenth = int(10 * point["env_steps"] / budget)
        if tenth > self.runs.get(run, 0):
            self.runs[run] = tenth
            self.console.print(f"{env_id} demos={n_demos} seed={seed}: {10 * tenth}% ({detail}), "
                               f"{point['wall_time_s']:.0f} s elapsed", highlight=False)

    def finished(self, row: dict) -> None:
        run = (row["env_id"], row["n_demos"], row["seed"])
        if self.live and run in self.runs:
            self.bars.remove_task(self.runs.pop(run))
        where = f"{row['env_id']} demos={row['n_demos']} seed={row['seed']}"
        if row["status"] != "ok":
            self.failed += 1
            self.bars.console.print(f"[red]failed[/red] {where}: {escape(str(row['error']))}")
        else:
            self.done += 1
            self.bars.console.print(
                f"{where}: return {row['mean_return']:.1f}, score {row['normalized_score']:.3f} "
                f"({row['env_steps']:,} env steps, {row['wall_time_s']:.0f} s)")
        self.bars.update(self.sweep_bar, completed=self.done + self.failed, description=self._sweep_text())


def board_score_cells(agent_name: str) -> dict[tuple[str, str, int], tuple[str, set[str]]]:
    """``(task, obs_type, n_demos) -> ("mean ± std (N seeds, version V", settings hashes)`` of
    the agent's rows on the checkout's leaderboard, to show next to a fresh result (empty if
    none); :func:`sweep_summary` closes the parenthesis, saying whether the settings differ."""
    from ifo_bench.record import find_leaderboard, read_record
    from ifo_bench.results import ResultsError

    path = find_leaderboard()
    try:
        record = read_record(path) if path is not None else None
    except ResultsError:
        return {}
    if record is None or record.empty:
        return {}
    cells = {}
    for version, rows in record[record["agent"] == agent_name].groupby("agent_version"):
        settings = _settings_by_cell(rows)
        for r in per_task(rows).itertuples():
            key = (r.task, r.obs_type, r.n_demos)
            cells[key] = (f"{score_cell(r.mean, r.std, r.seeds, 3)} ({plural(r.seeds, 'seed')}, version {version}",
                          settings.get(key, set()))
    return cells


def _settings_by_cell(rows: pd.DataFrame) -> dict[tuple[str, str, int], set[str]]:
    """``(task, obs_type, n_demos) -> the settings hashes that rows record`` (rows from before
    they were recorded add none)."""
    if "settings_sha256" not in rows:
        return {}
    recorded = rows[rows["settings_sha256"].map(lambda s: isinstance(s, str) and bool(s))]
    return {key: set(group) for key, group in recorded.groupby(["task", "obs_type", "n_demos"])["settings_sha256"]}


def sweep_summary(frame: pd.DataFrame, agent: str, version: str, protocol: str, output: Path) -> Table:
    """The agent's scores per task in ``frame`` (this version, this protocol: a table never
    averages versions), each beside the same cell on the leaderboard."""
    mine = frame[(frame["agent"] == agent) & (frame["agent_version"] == version) & (frame["protocol"] == protocol)]
    summary = Table(title=f"{agent}: normalized score, mean ± std over seeds ({output})")
    for column in ("task", "obs", "demos", "score", "seeds", "on the leaderboard"):
        summary.add_column(column, justify="left" if column in ("task", "obs", "demos") else "right")
    board = board_score_cells(agent)
    ours = _settings_by_cell(mine)
    for row in per_task(mine).itertuples():
        key = (row.task, row.obs_type, row.n_demos)
        cell = "-"
        if key in board:
            text, theirs = board[key]
            # the board's rows ran with other settings: the two cells are two computations
            other = theirs and ours.get(key) and not ours[key] <= theirs
            cell = text + (", other settings)" if other else ")")
        summary.add_row(row.task, row.obs_type, str(row.n_demos), score_cell(row.mean, row.std, row.seeds, 3),
                        str(row.seeds), cell)
    return summary
