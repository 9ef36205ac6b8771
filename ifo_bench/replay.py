"""Showing that a code change left a task's computation as it was: ``ifo-bench replay-check``.

The same short replay (:mod:`ifo_bench.replay_run`: 2,048 env steps in which every learned
part is updated, then 2 evaluation episodes) runs with the code of an earlier commit (a git
worktree, removed afterwards) and with the checkout's code, one process each, on this
machine. Where the two mean returns are equal bit for bit, with the same env steps, and the
task's settings are the same (their hashes where both commits record them; where the earlier
commit records none, the hash that the checkout's code reads from the earlier commit's config
files, for the reference agents, else the agent package's data files byte for byte), the
change is taken to leave that task's computation as it was: a line in the record's
``equivalences.csv`` links the two identities for that agent and task
(:mod:`ifo_bench.identity`), and the task's rows stand for the new code. Any difference, or
a failed replay, links nothing: that task's rows are re-run.

With config options (``--set SECTION.KEY=VALUE``, as ``scripts/tune.py`` takes them) both sides
replay with them over their task's files, and the link joins the identities of runs made with
them: how a tuning run's rows (whose settings hash has its options) stand for newer code.

Floats are exact only on one CPU kind, which is why both sides run here, now: the evidence
is the comparison, not either number.
"""

from __future__ import annotations

import datetime as dt
import json
import os
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ifo_bench.config_options import options_arguments, parse_options
from ifo_bench.envs.registration import obs_type_of, task_of
from ifo_bench.identity import Identity, add_equivalence, equivalences_path
from ifo_bench.snapshot import package_files_sha256

_RUNNER = Path(__file__).with_name("replay_run.py")
_LAUNCH = ("import runpy, sys; runner = sys.argv[3]; sys.argv = [runner, sys.argv[1], sys.argv[2], *sys.argv[4:]]; "
           "runpy.run_path(runner, run_name='__main__')")


@dataclass(frozen=True)
class Replay:
    """One side's replay: the agent's name and the identity its rows record, and what the
    replay computed."""

    name: str
    identity: Identity
    data_sha256: str
    status: str
    mean_return: str  # repr: every bit
    env_steps: int
    error: str
    git_commit: str
    settings_of_earlier_files: str = ""  # this code's settings hash of the task from an earlier commit's files


@dataclass(frozen=True)
class Verdict:
    """The comparison of one task's replays: ``same`` where the computation is unchanged."""

    env_id: str
    before: Replay | None
    after: Replay | None
    same: bool
    why: str
    linked: bool = False  # a new line was written to equivalences.csv


def run_replay(tree: Path, agent: str, env_id: str, timeout_s: float | None = None,
               earlier_configs: Path | None = None, options: dict[str, dict[str, Any]] | None = None) -> Replay:
    """The short replay of ``agent`` on ``env_id`` with the code of the checkout at ``tree``;
    ``earlier_configs``: an earlier commit's config folder whose settings for the task this
    code reports too (:attr:`Replay.settings_of_earlier_files`); ``options``: config options
    over the task's files (:mod:`ifo_bench.config_options`).

    Raises:
        RuntimeError: the replay process printed no result (its last line says why).
    """
    tree = Path(tree).resolve()
    with tempfile.TemporaryDirectory(prefix="ifo-bench-replay-path-") as links:
        # the reference agents' package of this tree, whatever checkout is installed
        (Path(links) / "ifo_bench_agents").symlink_to(tree / "agents")
        env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tree), links])}
        try:
            extra = ["" if earlier_configs is None else str(earlier_configs), json.dumps(options or {})]
            done = subprocess.run([sys.executable, "-c", _LAUNCH, agent, env_id, str(_RUNNER), *extra], cwd=tree,
                                  env=env, capture_output=True, text=True, timeout=timeout_s)
        except subprocess.TimeoutExpired:
            raise RuntimeError(f"the replay in {tree} ran over {timeout_s:.0f} s") from None
    lines = done.stdout.strip().splitlines()
    try:
        out = json.loads(lines[-1])
    except (IndexError, json.JSONDecodeError):
        last = (done.stderr.strip().splitlines() or ["no output"])[-1]
        raise RuntimeError(f"the replay in {tree} gave no result: {last[:300]}") from None
    for package in ("ifo_bench", "ifo_bench_agents"):
        if out.get(package) and not Path(out[package]).resolve().is_relative_to(tree):
            raise RuntimeError(f"the replay of {tree} ran another checkout's {package} ({out[package]})")
    data = package_files_sha256(Path(out["package_root"]), (".toml", ".json")) if out["package_root"] else ""
    return Replay(out["name"], Identity(out["version"], out["code_sha256"], out["settings_sha256"]), data,
                  out["status"], out["mean_return"], int(out["env_steps"]), out["error"], out["git_commit"],
                  out.get("settings_of_earlier_files", ""))


def compare(before: Replay, after: Replay) -> tuple[bool, str]:
    """Whether two replays show one computation, and why (or why not)."""
    if before.status != "ok" or after.status != "ok":
        failed = before if before.status != "ok" else after
        return False, f"a replay failed: {failed.error}"
    if (before.mean_return, before.env_steps) != (after.mean_return, after.env_steps):
        return False, (f"the replays differ: mean return {before.mean_return} in {before.env_steps:,} steps before, "
                       f"{after.mean_return} in {after.env_steps:,} after")
    if before.identity.settings and after.identity.settings:
        if before.identity.settings != after.identity.settings:
            return False, "the task's settings changed (its settings hash differs): its rows are re-run"
    elif after.identity.settings and after.settings_of_earlier_files:
        if after.settings_of_earlier_files != after.identity.settings:
            return False, ("the task's settings changed (the earlier commit's config files give another settings "
                           "hash): its rows are re-run")
    elif before.data_sha256 != after.data_sha256:
        return False, ("the agent's data files (.toml, .json) changed and the earlier commit records no settings "
                       "hash to tell whether this task's settings did: its rows are re-run")
    return True, f"bit-identical: mean return {after.mean_return} in {after.env_steps:,} steps"


def replay_check(agent: str, env_ids: list[str], against: str, repo: Path, leaderboard: Path | None, *,
                 timeout_s: float | None = None, settings: Sequence[str] = ()) -> list[Verdict]:
    """Replay ``agent`` on each of ``env_ids`` at commit ``against`` and with the checkout
    ``repo``'s code; where a task's computation is unchanged and its identity is not,
    link the two in ``leaderboard``'s equivalences (``None``: only compare). ``settings``:
    config options (``SECTION.KEY=VALUE``) both sides replay with.

    Raises:
        ValueError: a setting that :func:`~ifo_bench.config_options.parse_options` refuses.
        RuntimeError: ``against`` cannot be checked out.
    """
    from ifo_bench.evaluate import machine_label
    from ifo_bench.reproduce import checkout_commit

    options = parse_options(list(settings))
    set_arguments = (" " + options_arguments(list(settings))) if settings else ""

    verdicts: list[Verdict] = []
    with tempfile.TemporaryDirectory(prefix="ifo-bench-replay-") as name:
        try:
            tree = checkout_commit(repo, against, Path(name))
        except subprocess.CalledProcessError as exc:
            raise RuntimeError(f"cannot check out {against}: {exc.stderr.strip()[:200]}") from None
        try:
            for env_id in env_ids:
                try:
                    before = run_replay(tree, agent, env_id, timeout_s, options=options)
                    after = run_replay(repo, agent, env_id, timeout_s, earlier_configs=tree / "agents" / "configs",
                                       options=options)
                except RuntimeError as exc:
                    verdicts.append(Verdict(env_id, None, None, False, str(exc)))
                    continue
                same, why = compare(before, after)
                linked = False
                if same and before.identity != after.identity and leaderboard is not None:
                    linked = add_equivalence(equivalences_path(leaderboard), {
                        "agent": after.name, "env_id": env_id,
                        "from_version": before.identity.version, "from_code_sha256": before.identity.code,
                        "from_settings_sha256": before.identity.settings, "to_version": after.identity.version,
                        "to_code_sha256": after.identity.code, "to_settings_sha256": after.identity.settings,
                        "replay_return": after.mean_return, "replay_env_steps": after.env_steps,
                        "from_commit": before.git_commit, "to_commit": after.git_commit, "machine": machine_label(),
                        "date": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
                        "command": (f"ifo-bench replay-check {agent} --tasks {task_of(env_id)} "
                                    f"--obs {obs_type_of(env_id)} --against {before.git_commit}{set_arguments}"),
                    })
                verdicts.append(Verdict(env_id, before, after, same, why, linked))
        finally:
            subprocess.run(["git", "-C", str(repo), "worktree", "remove", "--force", str(tree)], capture_output=True)
    return verdicts
