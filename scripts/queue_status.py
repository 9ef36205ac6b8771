"""How far a queue of runs has got: done, failed, running (with its progress), waiting and held,
and the hours of one worker left at the rates its finished runs were measured at.

    python scripts/queue_status.py scripts/figure4_queue.txt scripts/tuning_queue_d3.txt
    bash scripts/figure4_campaign.sh status     # the campaign's queue and its side queues

A queue (``scripts/tuning_worker.sh``'s) holds one ``ifo-bench evaluate ...`` or ``python
scripts/tune.py ...`` command a line; ``# held: COMMAND`` marks a run that waits for a decision,
``# done: COMMAND`` a line whose runs have all finished (``--mark-done``): the workers pass over
both as comments (a finished line costs a worker a command's start, some seconds, at every
start: ~200 of them took ~12 minutes of both cores), and the status counts their runs as any
other's (a ``# done:`` line with a run not done is named: its mark is wrong).
Each command is read with its own parser (``ifo-bench evaluate``'s, ``tune.py``'s) and expanded
into its runs; a run's state comes from the results file it writes (``--output`` under
``--tree``, the worktree the workers run in; a tuning run's ``scripts/tuning_runs/<label>.csv``):
its row (``ok`` or ``failed``; the campaign's worktrees share the checkout's ``results/`` and
``scripts/tuning_runs/``, so the default ``--tree .`` sees them), a live claim (running: how far by
its partial curve), or a snapshot and no live claim (interrupted: a restarted worker at the
snapshot's commit resumes it). Runs
are matched by agent name, protocol, task, demo count and seed (not version: a queue runs one
version of each agent).

The estimate: each (agent, task) pair's median training seconds per env step over the finished
runs of every file the queue writes, times the env steps each unfinished run has left; a pair
with no finished run yet is counted as unmeasured, not guessed. Rates measured beside other
work on a shared machine are what the estimate repeats.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import shlex
import sys
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from ifo_bench.agent import resolve_agent
from ifo_bench.cli import build_parser, planned_runs
from ifo_bench.curves import curve_name, partial_curve_path
from ifo_bench.fileio import atomic_write_bytes
from ifo_bench.protocol import get_protocol
from ifo_bench.results import live_claims, read_results, training_rates
from ifo_bench.snapshot import snapshot_path, snapshot_steps
from ifo_bench.text import plural

sys.path.insert(0, str(Path(__file__).parent))  # tune.py, this script's neighbour
import tune  # noqa: E402

HELD = "# held:"
DONE = "# done:"
RECORD = [Path(__file__).parents[1] / "leaderboard" / name for name in ("leaderboard.csv", "diagnostics.csv")]
STATES = ("done", "failed", "running", "interrupted", "waiting", "held")


@dataclass(frozen=True)
class Run:
    """One run a queue line asks for, and where its row goes."""
    agent_spec: str
    protocol: str
    env_id: str
    n_demos: int
    seed: int
    output: Path
    held: bool
    label: str = ""  # a tuning run's label

    @property
    def budget(self) -> int:
        """The run's env-step budget under its protocol."""
        return get_protocol(self.protocol).budget(self.env_id)


@dataclass
class RunState:
    """Where a run stands (one of :data:`STATES`) and the env steps behind it."""
    state: str
    steps_done: int = 0


@dataclass
class Group:
    """One table row: its runs' states, the progress of those under way, and the hours left."""
    counts: dict[str, int] = field(default_factory=lambda: dict.fromkeys(STATES, 0))
    progress: list[str] = field(default_factory=list)
    hours_left: float = 0.0  # of the runs not held
    hours_held: float = 0.0
    unmeasured: int = 0


@dataclass(frozen=True)
class QueueLine:
    """One command line of a queue: its number, the command, its mark and its runs."""
    number: int
    command: str
    mark: str  # "" (a worker runs it), HELD or DONE
    runs: tuple[Run, ...]


def queue_lines(text: str, tree: Path) -> tuple[list[QueueLine], list[str]]:
    """The command lines of a queue file's text (and the lines that are neither comments nor known commands)."""
    lines, unknown = [], []
    for number, raw in enumerate(text.splitlines(), 1):
        line, mark = raw.strip(), ""
        for prefix in (HELD, DONE):
            if line.startswith(prefix):
                line, mark = line.removeprefix(prefix).strip(), prefix
        if not line or line.startswith("#"):
            continue
        errors = io.StringIO()
        try:
            with contextlib.redirect_stderr(errors):  # argparse prints its usage and exits on what it cannot read
                runs = tuple(_runs_of(shlex.split(line), tree, mark == HELD))
        except (SystemExit, ValueError) as exc:
            reason = errors.getvalue().strip().splitlines()[-1:] or [str(exc)]
            unknown.append(f"line {number}: {line} ({reason[0]})")
            continue
        lines.append(QueueLine(number, line, mark, runs))
    return lines, unknown


def _runs_of(words: list[str], tree: Path, held: bool) -> Iterable[Run]:
    if words[:2] == ["ifo-bench", "evaluate"]:
        args = build_parser().parse_args(words[1:])
        if args.output is None:
            raise ValueError("no --output (the status of a default output name needs the agent's process)")
        output = tree / args.output
        for env_id, n_demos, seed in planned_runs(args):
            yield Run(args.agent, args.protocol, env_id, n_demos, seed, output, held)
    elif words[:2] == ["python", "scripts/tune.py"]:
        args = tune.build_parser().parse_args(words[2:])
        output, protocol, (env_id, n_demos, seed) = tune.planned_run(args, tree / "scripts" / "tuning_runs")
        yield Run(args.agent, protocol, env_id, n_demos, seed, output, held, args.label)
    else:
        raise ValueError("not an `ifo-bench evaluate` or `python scripts/tune.py` command")


def agent_identity(spec: str) -> tuple[str, str]:
    """An agent spec's name and version, as its rows record them."""
    agent = resolve_agent(spec)
    return agent.name, str(agent.version)


def _steps_so_far(run: Run, key: dict, *, running: bool) -> int:
    """Env steps an unfinished run has behind it: its newest snapshot's (where a restart resumes), and
    for a running run its partial curve's last point (a killed run's partial curve is no progress: the
    next attempt replaces it)."""
    steps = 0
    partial = partial_curve_path(run.output, key)
    if running and partial.exists():
        for line in reversed(partial.read_text().splitlines()):  # the last line may be half-written (a kill)
            try:
                steps = int(json.loads(line)["env_steps"])
                break
            except (ValueError, KeyError, TypeError):
                continue
    return max(steps, snapshot_steps(snapshot_path(run.output, curve_name(key).removesuffix(".csv"))))


def _rows_of(run: Run, frame: pd.DataFrame, name: str) -> pd.Series:
    """Which rows of a non-empty results frame are of ``run`` (any version of agent ``name``)."""
    return ((frame["agent"] == name) & (frame["protocol"] == run.protocol) & (frame["env_id"] == run.env_id)
            & (frame["n_demos"] == run.n_demos) & (frame["seed"] == run.seed))


def run_state(run: Run, frame: pd.DataFrame, name: str, version: str) -> RunState:
    """Where a run stands, from its results file's rows, claim, partial curve and snapshots."""
    key = {"agent": name, "agent_version": version, "protocol": run.protocol, "env_id": run.env_id,
           "n_demos": run.n_demos, "seed": run.seed}
    if not frame.empty:
        mine = frame[_rows_of(run, frame, name)]
        if (mine["status"] == "ok").any():
            return RunState("done", run.budget)
        if (mine["status"] == "failed").any():
            return RunState("failed")
        claims = mine[mine["status"] == "running"]
        live = live_claims(claims).any()
        if not claims.empty:
            key["agent_version"] = str(claims["agent_version"].iloc[-1])
        if live:
            return RunState("running", _steps_so_far(run, key, running=True))
    steps = _steps_so_far(run, key, running=False)
    if run.held:
        return RunState("held", steps)
    return RunState("interrupted" if steps else "waiting", steps)


def run_finished(run: Run, frame: pd.DataFrame, name: str, version: str) -> bool:
    """Whether the command of ``run`` would pass over it as finished: an ``ok`` row of the same
    run (for ``ifo-bench evaluate``, of the agent's version as this checkout resolves it; for
    ``tune.py``, of the label's task and seed, as tune.py checks)."""
    if frame.empty:
        return False
    if run.label:
        same = (frame["env_id"] == run.env_id) & (frame["seed"] == run.seed)
    else:
        same = _rows_of(run, frame, name) & (frame["agent_version"] == version)
    return bool((same & (frame["status"] == "ok")).any())


@dataclass(frozen=True)
class Records:
    """The results files a queue's runs write and its agents' identities, each read once."""
    frames: dict[Path, pd.DataFrame]
    identities: dict[str, tuple[str, str]]  # agent spec -> (name, version)

    @classmethod
    def of(cls, runs: Iterable[Run]) -> Records:
        runs = list(runs)
        return cls({output: read_results(output) for output in dict.fromkeys(r.output for r in runs)},
                   {spec: agent_identity(spec) for spec in dict.fromkeys(r.agent_spec for r in runs)})

    def line_finished(self, line: QueueLine) -> bool:
        """Whether every run of ``line`` has finished (:func:`run_finished`)."""
        return all(run_finished(run, self.frames[run.output], *self.identities[run.agent_spec]) for run in line.runs)


def mark_done(queue: Path, tree: Path) -> list[int]:
    """Mark each line of ``queue`` whose runs have all finished as ``# done:`` (rewriting the file
    atomically: a worker reading it goes on reading the old one) and return the lines' numbers.
    Held lines stay as they are; a line with a failed, running or unrun run is left for a worker."""
    text = queue.read_text()  # read once: the numbers marked are those of the text rewritten
    lines, _ = queue_lines(text, tree)
    records = Records.of(run for line in lines for run in line.runs)
    finished = [line.number for line in lines if not line.mark and line.runs and records.line_finished(line)]
    if finished:
        rows = text.splitlines(keepends=True)
        for number in finished:
            rows[number - 1] = f"{DONE} {rows[number - 1].lstrip()}"
        atomic_write_bytes(queue, "".join(rows).encode())
    return finished


def group_of(run: Run, name: str) -> str:
    """The table row a run is counted in: its agent, protocol, task and results file, or its tuning label."""
    task = run.env_id.removeprefix("IfO/")
    return f"{run.label} ({task})" if run.label else f"{name} {run.protocol} {task} ({run.output.name})"


def seconds_per_step(frames: Iterable[pd.DataFrame]) -> dict[tuple[str, str], float]:
    """Median training seconds per env step of each (agent, env_id) over finished runs."""
    rows = [training_rates(f) for f in frames if not f.empty]
    if not rows:
        return {}
    return pd.concat(rows, ignore_index=True).groupby(["agent", "env_id"])["s_per_step"].median().to_dict()


def queue_status(queue: Path, tree: Path, rate_files: Iterable[Path] = ()
                 ) -> tuple[dict[str, Group], list[str], list[str]]:
    """Each table group's counts, progress and hours left; the lines not understood; and the
    ``# done:`` lines with a run that has not finished (no worker runs them while so marked).
    Rates come from the queue's own files first, then from ``rate_files`` (e.g. the record)."""
    lines, unknown = queue_lines(queue.read_text(), tree)
    runs = [run for line in lines for run in line.runs]
    records = Records.of(runs)
    rates = {**seconds_per_step(read_results(f) for f in rate_files), **seconds_per_step(records.frames.values())}
    wrong_marks = [f"line {line.number}: {line.command}" for line in lines
                   if line.mark == DONE and not records.line_finished(line)]
    groups: dict[str, Group] = {}
    for run in runs:
        name, version = records.identities[run.agent_spec]
        state = run_state(run, records.frames[run.output], name, version)
        group = groups.setdefault(group_of(run, name), Group())
        group.counts[state.state] += 1
        if state.state in ("running", "interrupted") or (state.state == "held" and state.steps_done):
            group.progress.append(f"s{run.seed}{'' if run.n_demos == 10 else f'/{run.n_demos}d'} "
                                  f"{state.steps_done / run.budget:.0%}")
        if state.state in ("done", "failed"):
            continue
        rate = rates.get((name, run.env_id))
        if rate is None:
            group.unmeasured += 1
        elif run.held:
            group.hours_held += rate * max(0, run.budget - state.steps_done) / 3600
        else:
            group.hours_left += rate * max(0, run.budget - state.steps_done) / 3600
    return groups, unknown, wrong_marks


def render(queue: Path, groups: dict[str, Group], unknown: list[str], wrong_marks: list[str],
           console: Console) -> None:
    """The queue's table (one row per agent, protocol and task, or tuning label) and its totals."""
    table = Table(title=str(queue))
    table.add_column("runs")
    for column in STATES:
        table.add_column(column, justify="right")
    table.add_column("in progress")
    table.add_column("hours left", justify="right")
    total = Group()
    for name, group in groups.items():
        hours = [f"{group.hours_left:.1f}"] if group.hours_left else []
        hours += [f"{group.hours_held:.1f} held"] if group.hours_held else []
        hours += [f"{group.unmeasured} unmeasured"] if group.unmeasured else []
        table.add_row(name, *(str(group.counts[s] or "") for s in STATES), ", ".join(group.progress), " + ".join(hours))
        for s in STATES:
            total.counts[s] += group.counts[s]
        total.hours_left += group.hours_left
        total.hours_held += group.hours_held
        total.unmeasured += group.unmeasured
    console.print(table)
    counts = ", ".join(f"{total.counts[s]} {s}" for s in STATES)
    console.print(f"{plural(sum(total.counts.values()), 'run')}: {counts}; about {total.hours_left:.1f} hours "
                  f"of one worker left at the measured rates, {total.hours_held:.1f} more for the held runs"
                  + (f"; {plural(total.unmeasured, 'run')} with no measured rate yet" if total.unmeasured else ""),
                  soft_wrap=True)
    for line in unknown:
        console.print(f"[yellow]not counted: {escape(line)}[/yellow]", soft_wrap=True)
    for line in wrong_marks:
        console.print(f"[red]marked done, but a run of it has not finished (no worker runs it until its "
                      f"'{DONE}' is removed): {escape(line)}[/red]", soft_wrap=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("queues", nargs="+", type=Path, help="queue files (scripts/tuning_worker.sh's)")
    parser.add_argument("--tree", type=Path, default=Path("."),
                        help="the worktree the queue's workers run in (where its --output paths lie; default: .)")
    parser.add_argument("--rates-from", nargs="*", type=Path, default=RECORD, metavar="CSV",
                        help="results files whose finished runs give rates where the queue's own have none "
                             "(default: the leaderboard's record and diagnostics)")
    parser.add_argument("--mark-done", action="store_true",
                        help=f"mark each line whose runs have all finished '{DONE} COMMAND' (the workers pass "
                             "over it) instead of printing the table")
    args = parser.parse_args(argv)
    console = Console(width=None if sys.stdout.isatty() else 160)
    for queue in args.queues:
        if not queue.is_file():
            raise SystemExit(f"no queue file {queue}")
        if args.mark_done:
            marked = mark_done(queue, args.tree)
            console.print(f"{queue}: {plural(len(marked), 'line')} marked done"
                          + (f" (lines {', '.join(map(str, marked))})" if marked else ""), soft_wrap=True)
            continue
        render(queue, *queue_status(queue, args.tree, args.rates_from), console)
    return 0


if __name__ == "__main__":
    sys.exit(main())
