"""The ``ifo-bench`` command line."""

from __future__ import annotations

import argparse
import os
import re
import sys
import time
from typing import Any

import gymnasium as gym
import numpy as np
from rich.console import Console
from rich.markup import escape
from rich.table import Table

import ifo_bench
from ifo_bench.envs.registration import obs_type_of
from ifo_bench.text import plural


def task_name(spelling: str) -> str:
    """The task that ``spelling`` names: any case, with or without the ``IfO/`` id around it
    (``hopper``, ``IfO/Hopper-v0``), or an unambiguous start of a name (``walker``)."""
    text = spelling.strip()
    pixel_id = re.fullmatch(r"(?:.*/)?(.+)-pixels-v\d+", text, flags=re.IGNORECASE)
    if pixel_id:
        raise argparse.ArgumentTypeError(
            f"{spelling} is a pixel id: name the task and choose the variant, e.g. --tasks "
            f"{pixel_id.group(1)} --obs pixels (the variant's current version)"
        )
    text = text.split("/")[-1].removesuffix("-v0").lower()
    exact = [t for t in ifo_bench.TASKS if t.lower() == text]
    matches = exact or [t for t in ifo_bench.TASKS if t.lower().startswith(text)] if text else []
    if len(matches) != 1:
        what = "names no task" if not matches else f"could be {', '.join(matches)}"
        raise argparse.ArgumentTypeError(f"{spelling!r} {what}; the tasks are: {', '.join(ifo_bench.TASKS)}")
    return matches[0]


# Wide enough for the tables when output goes to a file or a pipe.
console = Console(width=None if sys.stdout.isatty() else 140)


def _random_episode(env: gym.Env, seed: int) -> tuple[int, float, float]:
    """One episode of the random baseline's policy: (length, return, steps per second)."""
    from ifo_bench.rollout import UniformRandomPolicy, run_episode

    env.reset(seed=seed)  # loads the robot, so the rate below is of stepping (its reset included)
    start = time.perf_counter()
    episode = run_episode(env, UniformRandomPolicy(gym.spaces.flatdim(env.action_space), seed), seed)
    return episode.length, episode.episode_return, episode.length / (time.perf_counter() - start)


def cmd_tasks(args: argparse.Namespace) -> int:
    table = Table(title="ifo-bench tasks")
    table.add_column("id", no_wrap=True)
    table.add_column("observation", no_wrap=True)
    table.add_column("action", no_wrap=True)
    if args.rollout:
        for column in ("length", "return", "steps/s"):
            table.add_column(column, justify="right", no_wrap=True)
    for env_id in ifo_bench.ENV_IDS:
        env = ifo_bench.make(env_id)
        space = env.observation_space
        row = [env_id, f"{space.dtype} {space.shape}", f"float32 ({gym.spaces.flatdim(env.action_space)},)"]
        if args.rollout:
            length, total, rate = _random_episode(env, args.seed)
            row += [str(length), f"{total:.1f}", f"{rate:,.0f}"]
        table.add_row(*row)
        env.close()
    console.print(table)
    if args.rollout:
        console.print(f"one episode of uniform random actions per env (seed {args.seed}); episodes end at 1000 steps")
    return 0


def non_negative_minutes(text: str) -> float:
    """An argparse type: a number of minutes, 0 or more."""
    try:
        minutes = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of minutes") from None
    if not minutes >= 0 or minutes == float("inf"):
        raise argparse.ArgumentTypeError(f"{text!r}: give 0 or more minutes (0: a snapshot at every iteration)")
    return minutes


def cmd_demos_verify(args: argparse.Namespace) -> int:
    from ifo_bench.demos import DemoIntegrityError, read_manifest, verify_task
    from ifo_bench.experts import ExpertIntegrityError, verify_expert
    from ifo_bench.references import ReferencesIntegrityError

    table = Table(title="ifo-bench demos (and the experts they were recorded with)")
    for column in ("task", "episodes", "mean return", "sha256", "status"):
        table.add_column(column, no_wrap=True)
    failures = 0
    for task in args.task or list(ifo_bench.TASKS):
        try:
            arrays = verify_task(task)
            verify_expert(ifo_bench.get_env_id(task))
            manifest = read_manifest(task)
            (digest,) = manifest["files"].values()
            row = [task, str(len(arrays["episode_lengths"])), f"{np.mean(manifest['returns']):.1f}", digest[:16], "ok"]
        except (DemoIntegrityError, ExpertIntegrityError) as exc:
            failures += 1
            row = [task, "-", "-", "-", "FAILED"]
            console.print(f"[red]{task}: {escape(str(exc))}[/red]")
        table.add_row(*row)
    console.print(table)
    try:
        from ifo_bench.references import checksum_path, load_references

        load_references()
        console.print(f"references: ok (sha256 as in {checksum_path().name})")
    except ReferencesIntegrityError as exc:
        failures += 1
        console.print(f"[red]references: {escape(str(exc))}[/red]")
    return 1 if failures else 0


def cmd_demos_regenerate(args: argparse.Namespace) -> int:
    import tempfile
    from pathlib import Path

    from ifo_bench.demo_recording import regenerate, write_demos
    from ifo_bench.demos import N_DEMOS

    status = 0
    for task in args.task:
        episodes = args.demos or N_DEMOS
        if args.write:
            manifest = write_demos(task, episodes)
            console.print(f"{task}: wrote {episodes} episodes, sha256 {next(iter(manifest['files'].values()))}")
            continue
        out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="ifo-bench-demos-"))
        comparison = regenerate(task, episodes, out)
        console.print(
            ("[green]" if comparison.same else "[red]") + escape(comparison.message) + f"[/] (written to {out})"
        )
        status |= 0 if comparison.same else 1
    return status


def cmd_demos_export_minari(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ifo_bench.demos import DemoIntegrityError
    from ifo_bench.minari_export import export_minari

    if args.dataset_id and len(args.task) > 1:
        console.print("[red]--dataset-id names one dataset: export one task with it, or leave it out for the "
                      "default ids (ifo_bench/<task>[-pixels]/expert-vN)[/red]")
        return 2
    failed = 0
    for task in args.task:
        env_id = ifo_bench.get_env_id(task, args.obs)
        try:
            dataset = export_minari(env_id, dataset_id=args.dataset_id,
                                    datasets_path=Path(args.path) if args.path else None, n_demos=args.demos)
        # no extra; the id exists already or a bad --demos; no frozen references; demos missing or tampered
        except (ImportError, ValueError, LookupError, DemoIntegrityError) as exc:
            console.print(f"[red]{escape(str(exc))}[/red]")
            failed += 1
            continue
        console.print(
            f"{env_id}: wrote Minari dataset {dataset.spec.dataset_id} ({dataset.total_episodes} episodes, "
            f"{dataset.total_steps} steps) to {dataset.spec.data_path}; load it with "
            f"minari.load_dataset({dataset.spec.dataset_id!r})"
        )
    return 1 if failed else 0


def _mean_std(refs: dict, kind: str) -> str:
    return f"{refs[kind]['mean']:.1f} ± {refs[kind]['std']:.1f}" if kind in refs else "-"


def cmd_references(args: argparse.Namespace) -> int:
    from ifo_bench.references import compute_references, load_references

    table = compute_references(args.task, args.which) if args.action == "compute" else load_references()
    out = Table(title="ifo-bench reference returns")
    for column in ("task", "random", "expert", "episodes", "command"):
        out.add_column(column, no_wrap=column != "command")
    for task in ifo_bench.TASKS:
        refs = table.get(task, {})
        commands = "; ".join(refs[k]["command"] for k in ("random", "expert") if k in refs)
        episodes = "/".join(str(refs[k]["episodes"]) for k in ("random", "expert") if k in refs) or "-"
        out.add_row(task, _mean_std(refs, "random"), _mean_std(refs, "expert"), episodes, commands)
    console.print(out)
    return 0


def cmd_agents(args: argparse.Namespace) -> int:
    from ifo_bench.agent import registered_agents

    table = Table(title="ifo-bench agents (entry-point group ifo_bench.agents)")
    for column in ("name", "entry point", "version"):
        table.add_column(column, no_wrap=True)
    for name, ep in sorted(registered_agents().items()):
        try:
            version = str(getattr(ep.load(), "version", "?"))
        except Exception as exc:  # a broken plug-in is listed, not fatal
            version = f"[red]cannot load: {escape(str(exc))}[/red]"
        table.add_row(name, ep.value, version)
    console.print(table)
    console.print("Any agent also runs as module:Class or path/to/agent.py.")
    return 0


def planned_runs(args: argparse.Namespace) -> list[tuple[str, int, int]]:
    """The ``(env_id, n_demos, seed)`` runs an ``ifo-bench evaluate`` command line asks for
    (``ValueError``: a task, demo count or seed its protocol lacks)."""
    from ifo_bench.protocol import get_protocol

    protocol = get_protocol(args.protocol)
    obs = args.obs or ("pixels" if all(obs_type_of(e) == "pixels" for e in protocol.env_ids) else "state")
    env_ids = [ifo_bench.get_env_id(t, obs) for t in args.tasks] if args.tasks else None
    return protocol.runs(env_ids, args.demos, args.seeds)


def cmd_evaluate(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ifo_bench.cli_views import RunProgress, sweep_summary
    from ifo_bench.evaluate import plan_runs, sweep
    from ifo_bench.harness.server import AgentFailed, describe_agent
    from ifo_bench.protocol import get_protocol

    protocol = get_protocol(args.protocol)
    try:
        agent = describe_agent(args.agent, sandboxed=not args.no_sandbox)
    except (LookupError, FileNotFoundError, TypeError, ValueError, ImportError, AgentFailed) as exc:
        console.print(f"[red]{escape(str(exc))}[/red]")
        return 2
    try:
        runs = planned_runs(args)
    except ValueError as exc:
        console.print(f"[red]{escape(str(exc))}[/red]")
        return 2
    output = Path(args.output or f"results/{agent.name}-{protocol.name}.csv")
    from ifo_bench.evaluate import code_change, errors_dir
    from ifo_bench.record import record_computations

    refusal = _record_refusal(output)
    if refusal:
        console.print(f"[red]{escape(refusal)}[/red]")
        return 2
    plan = plan_runs(output, agent, protocol.name, runs, retry_failed=args.retry_failed)
    todo = plan.pending
    changed = code_change(output, agent, {env_id for env_id, _, _ in runs}, record_computations())
    if changed and todo:  # new rows would join rows of another computation
        console.print(f"[red]{escape(changed)}[/red]")
        return 2
    recorded_failed = len(plan.failed)
    console.print(
        f"{agent.name} {agent.version}: {plural(len(runs), 'run')} of the {protocol.name} protocol, "
        f"{len(runs) - len(todo)} already in {output}, {len(todo)} to run "
        f"({args.backend}, {plural(args.workers, 'worker')})"
    )
    if recorded_failed:
        console.print(
            f"[yellow]{recorded_failed} of the recorded runs failed; re-run them with --retry-failed[/yellow]"
        )
    if changed:  # every run is in already: nothing is added, so nothing is mixed
        console.print(f"[yellow]nothing to run; note that {escape(changed)}[/yellow]")
    watch = RunProgress(console, protocol, len(todo))
    try:
        with watch:
            frame = sweep(args.agent, protocol.name, todo, output, workers=args.workers, backend=args.backend,
                          address=args.address, on_row=watch.finished, time_limit_s=args.time_limit,
                          on_progress=watch.point,
                          snapshot_every_s=None if args.snapshot_minutes is None else 60 * args.snapshot_minutes,
                          sandboxed=not args.no_sandbox, agent_info=agent)
    except KeyboardInterrupt:
        console.print(f"[yellow]interrupted: {watch.done} run(s) finished and {watch.failed} failed in this sweep, "
                      f"all kept in {output}; run the same command again to resume (runs in progress go on from "
                      "their last snapshot)[/yellow]")
        return 130
    failed = watch.failed
    console.print(sweep_summary(frame, agent.name, str(agent.version), protocol.name, output))
    if failed:
        console.print(f"[red]{failed} run(s) failed; their errors are in {output}, their tracebacks in "
                      f"{errors_dir(output)}[/red]")
    still_failed = recorded_failed if not args.retry_failed else 0
    if still_failed and not failed:
        console.print(f"[red]{still_failed} recorded run(s) of these failed; re-run them with --retry-failed[/red]")
    return 1 if failed or still_failed else 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ifo_bench.record import find_leaderboard
    from ifo_bench.reproduce import choose_rows, load_rows, reproduce, spread_rows, summary
    from ifo_bench.results import ResultsError

    source = Path(args.results) if args.results else _leaderboard_file(None)
    if source is None:
        return 2
    record_path = find_leaderboard()
    try:
        frame = load_rows(source)
        # the seeds that judge a difference: the file's and the checkout's record's
        record = load_rows(record_path) if record_path is not None and record_path.resolve() != source.resolve() \
            else None
    except ResultsError as exc:
        console.print(f"[red]{escape(str(exc))}[/red]")
        return 2
    repo = Path(subprocess_output(["git", "rev-parse", "--show-toplevel"]) or ".")
    rows = choose_rows(frame, args.agents, args.sample, args.seed)
    console.print(
        f"re-running {len(rows)} of the {len(frame)} rows of {source} at their commits (in worktrees of {repo})"
    )
    table = Table(title=f"ifo-bench reproduce {source}")
    for column in ("agent", "version", "task", "obs", "demos", "seed", "commit", "recorded", "now", "verdict"):
        table.add_column(column)
    results = reproduce(spread_rows(frame, record), rows, repo, timeout_s=args.timeout)
    for r in results:
        row = r.row
        table.add_row(row["agent"], str(row["agent_version"]), row["task"], row["obs_type"], str(row["n_demos"]),
                      str(row["seed"]), str(row["git_commit"])[:8], f"{row['normalized_score']:.4f}",
                      "-" if r.new_score is None else f"{r.new_score:.4f}", escape(r.verdict))
    console.print(table)
    counts = summary(results)
    console.print(", ".join(f"{n} {kind}" for kind, n in counts.items() if n) or "no rows")
    return 1 if counts["OUTSIDE"] or counts["DIFFERENT"] or counts["could not run"] else 0


def cmd_replay_check(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ifo_bench.replay import replay_check

    leaderboard = None if args.dry_run else _leaderboard_file(args.leaderboard)
    if leaderboard is None and not args.dry_run:
        return 2
    repo = Path(subprocess_output(["git", "rev-parse", "--show-toplevel"]) or ".")
    env_ids = [ifo_bench.get_env_id(t, args.obs) for t in args.tasks]
    console.print(f"replaying {args.agent} on {len(env_ids)} task(s) at {args.against} and with the code of {repo}")
    try:
        verdicts = replay_check(args.agent, env_ids, args.against, repo, leaderboard, timeout_s=args.timeout,
                                settings=args.set)
    except (RuntimeError, ValueError) as exc:
        console.print(f"[red]{escape(str(exc))}[/red]")
        return 2
    from ifo_bench.config_options import options_arguments

    title = f"ifo-bench replay-check {args.agent} --against {args.against} {options_arguments(args.set)}"
    table = Table(title=title.strip())
    for column in ("task", "before", "after", "same computation", "why"):
        table.add_column(column)
    for v in verdicts:
        before = str(v.before.identity) if v.before else "-"
        after = str(v.after.identity) if v.after else "-"
        same = ("yes, linked" if v.linked else "yes") if v.same else "NO"
        table.add_row(v.env_id, escape(before), escape(after), same, escape(v.why))
    console.print(table)
    if any(v.linked for v in verdicts) and leaderboard is not None:
        from ifo_bench.identity import equivalences_path

        console.print(f"wrote {sum(v.linked for v in verdicts)} link(s) to {equivalences_path(leaderboard)}: "
                      "commit it with the rows it keeps")
    return 0 if all(v.same for v in verdicts) else 1


def subprocess_output(command: list[str]) -> str:
    """A command's stripped output, or '' if it fails."""
    import subprocess

    try:
        return subprocess.run(command, capture_output=True, text=True, timeout=10, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""


def _record_refusal(output) -> str | None:
    """Why ``evaluate`` may not write its results to ``output`` (``None``: it may): the record
    and everything in the leaderboard's folder change only through ``ifo-bench submit``, and
    a folder is not a results file."""
    from pathlib import Path

    from ifo_bench.record import find_leaderboard

    real = Path(os.path.realpath(output))
    if real.is_dir():
        return f"--output {output} is a folder; give a results CSV, e.g. {Path(output) / 'my-agent-quick.csv'}"
    board = find_leaderboard()  # the checkout's, also from a folder below it
    # the checkout's leaderboard folder, and a leaderboard/ in the working directory (a checkout being set up)
    folders = {Path(os.path.realpath("leaderboard"))} | ({Path(os.path.realpath(board.parent))} if board else set())
    inside = any(folder in real.parents for folder in folders)
    if inside or real.name in ("leaderboard.csv", "diagnostics.csv"):
        return (f"--output {output} is {'in the leaderboard folder' if inside else 'a leaderboard record'}: evaluate "
                "writes to results/ (the default) and rows reach the board only through ifo-bench submit FILE, "
                "which checks them")
    return None


def cmd_leaderboard(args: argparse.Namespace) -> int:
    from ifo_bench.leaderboard import rich_tables, write_outputs
    from ifo_bench.record import read_record
    from ifo_bench.results import ResultsError, exclusive

    board = _leaderboard_file(args.leaderboard)
    if board is None:
        return 2

    with exclusive(board):  # no submit changes the record while its tables and plots are made
        try:
            frame = read_record(board)
        except ResultsError as exc:
            console.print(f"[red]{escape(str(exc))}[/red]")
            return 2
        if frame.empty:
            console.print(f"{board} has no rows yet; add some with: ifo-bench submit results.csv")
            return 0
        for table in rich_tables(frame):
            console.print(table)
        for path in write_outputs(frame, board.parent, args.plot_agents):
            console.print(f"wrote {path}")
    return 0


def _leaderboard_file(given: str | None):
    """``--leaderboard`` if given, else the checkout's record; ``None`` (after saying why) outside one."""
    from pathlib import Path

    from ifo_bench.record import find_leaderboard

    if given:
        return Path(given)
    found = find_leaderboard()
    if found is None:
        console.print("[red]no ifo-bench checkout here (no leaderboard/leaderboard.csv beside a pyproject.toml in this "
                      "folder or above it): run from the checkout, or name the record with --leaderboard PATH[/red]")
    return found


def cmd_submit(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ifo_bench.record import diagnostics_record, submit
    from ifo_bench.results import ResultsError

    board = _leaderboard_file(args.leaderboard)
    if board is None:
        return 2
    try:
        added, same = submit(Path(args.results), board, finished_only=args.finished_only, diagnostics=args.diagnostics,
                             archive_old=args.archive_old, on_archive=lambda line: console.print(escape(line)))
    except ResultsError as exc:
        console.print(f"[red]refused: {escape(str(exc))}[/red]")
        return 2
    record = diagnostics_record(board) if args.diagnostics else board
    console.print(f"{added} row(s) added to {record}, {same} already there")
    return 0


class _OldSpelling(argparse.Action):
    """An option's spelling from before the CLI had one grammar: still accepted for one release,
    hidden from ``--help``, with a line on stderr saying what to write instead."""

    def __init__(self, option_strings: list[str], dest: str, new: str, **kwargs):
        super().__init__(option_strings, dest, **kwargs)
        self.new = new

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        Console(stderr=True).print(f"[yellow]{option_string} is deprecated and goes in the next release; "
                                   f"write {self.new}[/yellow]")
        setattr(namespace, self.dest, values)


def _option(parser: argparse.ArgumentParser, new: str, *old: str, required: bool = False, **kwargs) -> None:
    """The option ``new``, and its ``old`` spellings (:class:`_OldSpelling`). A required one is
    checked after parsing (:func:`_check_required`): argparse would not count an old spelling."""
    action = parser.add_argument(new, **kwargs)
    same: dict[str, Any] = {key: value for key, value in (("nargs", action.nargs), ("type", action.type))
                            if value is not None}
    for spelling in old:
        parser.add_argument(spelling, action=_OldSpelling, new=new, dest=action.dest, metavar=action.metavar,
                            help=argparse.SUPPRESS, **same)
    if required:
        parser.set_defaults(_required=[*(parser.get_default("_required") or []), (action.dest, new, parser)])


def _check_required(args: argparse.Namespace) -> None:
    for dest, flag, parser in getattr(args, "_required", []):
        if getattr(args, dest) is None:
            parser.error(f"the following arguments are required: {flag}")


def build_parser() -> argparse.ArgumentParser:
    from ifo_bench.protocol import PROTOCOLS

    parser = argparse.ArgumentParser(
        prog="ifo-bench",
        description="ifo-bench: the benchmark for imitation from observation (GAIfO, Torabi et al., ICML 2019).",
    )
    parser.add_argument("--version", action="version", version=f"ifo-bench {ifo_bench.__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    tasks = sub.add_parser("tasks", help="list the registered tasks; --rollout runs a random episode in each")
    tasks.add_argument("--rollout", action="store_true", help="run one seeded random-policy episode per env")
    tasks.add_argument("--seed", type=int, default=0, help="with --rollout: the reset and action seed (default: 0)")
    tasks.set_defaults(func=cmd_tasks)

    demos = sub.add_parser("demos", help="check or rebuild the frozen demonstrations")
    demos_sub = demos.add_subparsers(dest="demos_command", required=True)
    verify = demos_sub.add_parser("verify", help="check every demo file against its manifest (sha256)")
    _option(verify, "--tasks", "--task", dest="task", nargs="+", type=task_name, metavar="TASK",
            help="tasks to check (default: all)")
    verify.set_defaults(func=cmd_demos_verify)
    regen = demos_sub.add_parser(
        "regenerate",
        help="re-roll the frozen expert with the recorded seeds and compare with the shipped demos",
    )
    _option(regen, "--tasks", "--task", dest="task", nargs="+", required=True, type=task_name, metavar="TASK",
            help="tasks whose demos to re-roll (required)")
    _option(regen, "--demos", "--episodes", dest="demos", type=int, metavar="N",
            help="the first N demos, by their recorded seeds (default: all 50)")
    _option(regen, "--output", "--out", dest="out", metavar="FOLDER",
            help="folder for the new files (default: a temporary folder)")
    regen.add_argument("--write", action="store_true", help="overwrite the shipped files instead of comparing")
    regen.set_defaults(func=cmd_demos_regenerate)
    export = demos_sub.add_parser(
        "export-minari", help="write a task's frozen demos as a Minari dataset (needs the minari extra)"
    )
    _option(export, "--tasks", "--task", dest="task", nargs="+", required=True, type=task_name, metavar="TASK",
            help="the tasks whose demos to export, one dataset each (required)")
    export.add_argument("--obs", choices=["state", "pixels"], default="state",
                        help="observations of the low-dim or the pixel variant (default: state)")
    _option(export, "--demos", "--episodes", dest="demos", type=int, metavar="N",
            help="the first N demos (default: all 50)")
    export.add_argument("--dataset-id", help="the Minari dataset id (default: ifo_bench/<task>[-pixels]/expert-vN, "
                        "N the env id's version)")
    _option(export, "--output", "--path", dest="path", metavar="FOLDER",
            help="Minari datasets folder (default: $MINARI_DATASETS_PATH or ~/.minari/datasets)")
    export.set_defaults(func=cmd_demos_export_minari)

    refs = sub.add_parser("references", help="show or recompute the random and expert reference returns")
    refs_sub = refs.add_subparsers(dest="references_command", required=True)
    show = refs_sub.add_parser("show", help="print the frozen reference returns and the commands that made them")
    show.set_defaults(func=cmd_references, action="show")
    compute = refs_sub.add_parser("compute", help="re-measure reference returns and write them to the package data")
    _option(compute, "--tasks", "--task", dest="task", nargs="+", default=list(ifo_bench.TASKS), type=task_name,
            metavar="TASK", help="tasks to measure (default: all)")
    compute.add_argument("--which", nargs="+", default=["random", "expert"], choices=["random", "expert"],
                         help="which references (default: both)")
    compute.set_defaults(func=cmd_references, action="compute")

    agents = sub.add_parser("agents", help="list the agents available by name")
    agents.set_defaults(func=cmd_agents)

    evaluate = sub.add_parser("evaluate", help="run the protocol for an agent and write one CSV row per run")
    evaluate.add_argument("agent", help="an agent name (see ifo-bench agents), module:Class, or path/to/agent.py")
    evaluate.add_argument("--protocol", default="quick", choices=list(PROTOCOLS),
                          help="which protocol's runs (default: quick; see docs/protocol.md)")
    _option(evaluate, "--tasks", "--task", nargs="+", type=task_name, metavar="TASK",
            help="restrict to these tasks (any case, the full id, or a unique start: hopper, walker)")
    evaluate.add_argument("--obs", choices=["state", "pixels"],
                          help="with --tasks: which variant (default: pixels for the pixels protocol, else state)")
    evaluate.add_argument("--demos", nargs="+", type=int, help="restrict to these demo counts")
    evaluate.add_argument("--seeds", nargs="+", type=int, help="restrict to these seeds")
    evaluate.add_argument("--output", help="results CSV (default: results/<agent>-<protocol>.csv); re-running resumes")
    evaluate.add_argument("--workers", type=int, default=1, help="local worker processes")
    evaluate.add_argument("--backend", choices=["local", "ray"], default="local",
                          help="local processes, or a Ray cluster (the ray extra); default: local")
    evaluate.add_argument("--address", help="Ray cluster address (with --backend ray; default: start a local one)")
    evaluate.add_argument("--retry-failed", action="store_true", help="re-run runs recorded as failed")
    evaluate.add_argument(
        "--time-limit",
        type=float,
        metavar="SECONDS",
        help="wall-clock limit per run (default: the protocol's, 10 min + 1 s per 100 budgeted steps)",
    )
    evaluate.add_argument("--snapshot-minutes", type=non_negative_minutes, default=10.0, metavar="MINUTES",
                          help="least wall time between two mid-run snapshots of a run, from which a killed run "
                               "resumes when the command is run again (default: 10; 0: at every iteration)")
    evaluate.add_argument("--no-snapshots", dest="snapshot_minutes", action="store_const", const=None,
                          help="take no mid-run snapshots (a killed run starts again from step 0)")
    evaluate.add_argument("--no-sandbox", action="store_true",
                          help="do not restrict the agent's process (Landlock: the expert and demo files hidden, "
                               "the checkout read-only); its rows then record sandbox=none")
    evaluate.set_defaults(func=cmd_evaluate)

    again = sub.add_parser("reproduce", help="re-run recorded rows at their commits and compare the scores")
    again.add_argument("results", nargs="?", help="a results CSV or the record (default: the checkout's leaderboard)")
    again.add_argument("--agents", nargs="+", metavar="AGENT", help="only these agents' rows")
    again.add_argument("--sample", type=int, metavar="N", help="a random sample of N rows (drawn with --seed)")
    again.add_argument("--seed", type=int, default=0, help="the sample's seed (default 0)")
    again.add_argument("--timeout", type=float, metavar="SECONDS", help="give up on a row after this long")
    again.set_defaults(func=cmd_reproduce)

    check = sub.add_parser("replay-check", help="show that a code change left a task's computation as it was "
                                                "(a short replay at a commit and now, bit for bit)")
    check.add_argument("agent", help="an agent name, module:Class, or path/to/agent.py")
    _option(check, "--tasks", nargs="+", required=True, type=task_name, metavar="TASK", help="the tasks to replay")
    check.add_argument("--obs", choices=["state", "pixels"], default="state",
                       help="which variant of the tasks (default: state)")
    check.add_argument("--against", required=True, metavar="COMMIT",
                       help="the earlier commit (that of the record's rows: their git_commit)")
    _option(check, "--leaderboard", dest="leaderboard", metavar="CSV",
            help="the record whose equivalences.csv gets the links (default: the checkout's)")
    check.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                       help="a config option over the task's files on both sides (repeatable; a TOML value, as "
                            "scripts/tune.py's --set): links the identities of tuning runs made with it")
    check.add_argument("--dry-run", action="store_true", help="compare only; write no link")
    check.add_argument("--timeout", type=float, metavar="SECONDS", help="give up on a replay after this long")
    check.set_defaults(func=cmd_replay_check)

    board = sub.add_parser("leaderboard", help="print the leaderboard and write its tables and plots")
    _option(board, "--leaderboard", "--file", dest="leaderboard", metavar="CSV",
            help="the record (default: the checkout's leaderboard/leaderboard.csv)")
    board.add_argument("--plot-agents", nargs="+", metavar="AGENT",
                       help="agents the plots show besides the paper's four (default: all of a board of at most "
                            "12 agents, else the shipped reference agents)")
    board.set_defaults(func=cmd_leaderboard)

    submit = sub.add_parser("submit", help="validate a results CSV and merge it into the leaderboard")
    submit.add_argument("results", help="a results CSV written by ifo-bench evaluate")
    submit.add_argument("--finished-only", action="store_true",
                        help="leave out rows of runs still running or failed (a sweep in progress) instead of refusing")
    _option(submit, "--leaderboard", "--file", dest="leaderboard", metavar="CSV",
            help="the record (default: the checkout's leaderboard/leaderboard.csv)")
    submit.add_argument("--archive-old", action="store_true",
                        help="a new version of an agent moves the record's rows of its other versions to "
                             "leaderboard/archive/ (without it such a submission is refused)")
    submit.add_argument("--diagnostics", action="store_true",
                        help="merge rows that the leaderboard refuses (diagnostic protocols such as long, reference "
                             "lines that read the task's reward) into diagnostics.csv beside the leaderboard")
    submit.set_defaults(func=cmd_submit)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    _check_required(args)
    if args.command is None:
        parser.print_help()
        return 0
    from ifo_bench.demos import DemoIntegrityError
    from ifo_bench.experts import ExpertIntegrityError
    from ifo_bench.references import ReferencesIntegrityError

    try:
        return args.func(args)
    except (ReferencesIntegrityError, DemoIntegrityError, ExpertIntegrityError) as exc:  # the frozen data: one line
        console.print(f"[red]{escape(str(exc))}[/red]")
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
