"""Re-running recorded rows from their commit, and judging how far each score moved.

``ifo-bench reproduce FILE`` takes rows of a results file or the record (all, some agents',
or a random sample), and re-runs each in a clean checkout of the commit it records (a git
worktree, removed afterwards), with its agent, protocol, task, demo count and seed, through
``ifo-bench evaluate`` there. Each new score is compared with the recorded one. A run
repeats bit for bit on the same CPU kind: the same CPU model under the same kernels of
torch (the row's ``machine`` names both, e.g. ``AMD EPYC (AVX512)``), so a row of this CPU's
model made under kernels it also has (an AVX2 row on an AVX-512 machine) is re-run under
them (``ATEN_CPU_CAPABILITY``) and must be exact too. Elsewhere float rounding differs
(docs/experts-and-demos.md, "What is exact where") and the difference is judged against
the seed-to-seed spread of the same agent, task and demo count.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from ifo_bench.results import KEY, ResultsError, read_results


@dataclass(frozen=True)
class Reproduction:
    """One row re-run: the recorded and the new score and the verdict."""

    row: dict
    new_score: float | None
    verdict: str  # "exact", "within the seed spread", "OUTSIDE the seed spread", "could not run: ..."

    @property
    def difference(self) -> float | None:
        return None if self.new_score is None else self.new_score - float(self.row["normalized_score"])


def choose_rows(frame: pd.DataFrame, agents: list[str] | None = None, sample: int | None = None,
                seed: int = 0) -> pd.DataFrame:
    """The finished rows to re-run: those of ``agents`` (default all), ``sample`` of them at
    random (drawn with ``seed``) if given."""
    rows = frame[frame["status"] == "ok"]
    if agents:
        rows = rows[rows["agent"].isin(agents)]
    if sample is not None and sample < len(rows):
        rows = rows.sample(n=sample, random_state=seed)
    return rows


def spread_rows(frame: pd.DataFrame, record: pd.DataFrame | None) -> pd.DataFrame:
    """The rows that give each re-run row its seed spread: ``frame``'s and, where given, the
    record's, each run once. A sample file or a fresh results file often holds one seed of a
    cell, whose spread alone would be 0 and call any difference outside it."""
    if record is None or record.empty:
        return frame
    return pd.concat([frame, record], ignore_index=True).drop_duplicates(subset=KEY)


def seed_spread(frame: pd.DataFrame, row: dict) -> float:
    """The std of the normalized score over the seeds of the row's agent, version, task and
    demo count in ``frame`` (0 with fewer than two seeds)."""
    same = frame[(frame["status"] == "ok") & (frame["agent"] == row["agent"]) &
                 (frame["agent_version"].astype(str) == str(row["agent_version"])) &
                 (frame["env_id"] == row["env_id"]) & (frame["n_demos"] == row["n_demos"])]
    return float(same["normalized_score"].std()) if len(same) > 1 else 0.0


def cpu_kind_of(machine: str) -> str:
    """The CPU kind in a row's ``machine`` (``host (Linux x86_64, KIND, N CPUs)``): ``MODEL
    (CAPABILITY)``, several joined by `` then `` for a run resumed on other kinds, the model
    alone in rows from before the capability was recorded, '' in rows from before the model
    was."""
    if " (" not in machine or not machine.endswith(" CPUs)"):
        return ""
    inner = machine[machine.index(" (") + 2: -1].rsplit(", ", 1)[0]  # less ", N CPUs"
    return inner.split(", ", 1)[1] if ", " in inner else ""


#: A CPU kind recorded in full: the model and, in brackets, the instruction set of torch's kernels.
FULL_KIND = re.compile(r".+ \([A-Za-z0-9_]+\)")


def checkout_commit(repo: Path, commit: str, folder: Path) -> Path:
    """A worktree of ``repo`` at ``commit`` in ``folder`` (made once), with the reference
    agents importable under their package name; ``git worktree remove`` ends it."""
    tree = folder / f"checkout-{commit[:12]}"
    if not tree.exists():
        subprocess.run(["git", "-C", str(repo), "worktree", "add", "--detach", str(tree), commit], check=True,
                       capture_output=True, text=True)
        (tree / "ifo_bench_agents").symlink_to("agents")  # the reference agents' package name
    return tree


#: torch's CPU capabilities (``ATEN_CPU_CAPABILITY``), lowest first: a CPU runs its own and every one below.
CAPABILITIES = ("DEFAULT", "AVX2", "AVX512")


def _model_and_capability(kind: str) -> tuple[str, str]:
    """``("AMD EPYC", "AVX512")`` of ``AMD EPYC (AVX512)``; ``(kind, "")`` where the kind
    names the model only."""
    return (kind[: kind.rindex(" (")], kind[kind.rindex(" (") + 2: -1]) if FULL_KIND.fullmatch(kind) else (kind, "")


def kernels_to_try(row_kind: str, here: str) -> list[str | None]:
    """Which of torch's kernels to re-run a row under, in order (``None``: this CPU's own), so
    that a row made on this CPU model under kernels it can run repeats bit for bit: a row of
    another capability that this CPU has (an AVX2 row on an AVX-512 machine) under the row's;
    a row that names its model only, under this CPU's own, then each lower capability (the
    row's are one of them); any other row once, under this CPU's own."""
    model, capability = _model_and_capability(row_kind)
    here_model, here_capability = _model_and_capability(here)
    if " then " in row_kind or not model or model != here_model or here_capability not in CAPABILITIES:
        return [None]
    below = list(CAPABILITIES[: CAPABILITIES.index(here_capability)])
    if not capability:
        return [None, *reversed(below)]
    return [capability] if capability in below else [None]


def reproduce(
    frame: pd.DataFrame, rows: pd.DataFrame, repo: Path, *, timeout_s: float | None = None
) -> list[Reproduction]:
    """Re-run ``rows`` (of ``frame``, whose seeds give each row's spread) at their commits in
    worktrees of the git repository ``repo``; returns one :class:`Reproduction` per row."""
    from ifo_bench.evaluate import machine_label

    here = cpu_kind_of(machine_label())
    out: list[Reproduction] = []
    with tempfile.TemporaryDirectory(prefix="ifo-bench-reproduce-") as name:
        folder = Path(name)
        try:
            for row in rows.to_dict("records"):
                commit = str(row["git_commit"])
                if not commit or commit.endswith("-dirty"):
                    out.append(Reproduction(row, None, f"could not run: no clean commit recorded ({commit or 'none'})"))
                    continue
                try:
                    tree = checkout_commit(repo, commit, folder)
                except subprocess.CalledProcessError as exc:
                    out.append(
                        Reproduction(row, None, f"could not run: git worktree failed ({exc.stderr.strip()[:120]})")
                    )
                    continue
                recorded, tried = float(row["normalized_score"]), []
                for kernels in kernels_to_try(cpu_kind_of(str(row["machine"])), here):
                    score = _rerun(row, tree, folder / f"{len(out)}-{kernels}.csv", kernels, timeout_s)
                    tried.append(kernels or _model_and_capability(here)[1])
                    if isinstance(score, str) or score == recorded:
                        break
                if isinstance(score, str):
                    out.append(Reproduction(row, None, score))
                else:
                    verdict = _verdict(row, score, seed_spread(frame, row), here, kernels, tried)
                    out.append(Reproduction(row, score, verdict))
        finally:
            for tree in folder.glob("checkout-*"):
                subprocess.run(
                    ["git", "-C", str(repo), "worktree", "remove", "--force", str(tree)], capture_output=True
                )
            shutil.rmtree(folder, ignore_errors=True)
    return out


def _rerun(row: dict, tree: Path, results: Path, kernels: str | None, timeout_s: float | None) -> float | str:
    """The row's run again through ``tree``'s ``ifo-bench evaluate`` (under torch's
    ``kernels`` where given): its new score, or why it could not run."""
    command = [sys.executable, "-m", "ifo_bench", "evaluate", row["agent"], "--protocol", row["protocol"],
               "--tasks", row["task"], "--obs", row["obs_type"], "--demos", str(row["n_demos"]),
               "--seeds", str(row["seed"]), "--output", str(results)]  # options every commit's CLI has
    env = {**os.environ, "PYTHONPATH": str(tree)}
    if kernels is not None:
        env["ATEN_CPU_CAPABILITY"] = kernels.lower()
    try:
        done = subprocess.run(command, cwd=tree, env=env, capture_output=True, text=True, timeout=timeout_s)
    except subprocess.TimeoutExpired:
        return f"could not run: over {timeout_s:.0f} s"
    new = read_results(results) if results.exists() else pd.DataFrame()
    key = tuple(str(row[k]) for k in KEY)
    match = new[[tuple(str(r[k]) for k in KEY) == key for r in new.to_dict("records")]] if len(new) else new
    if match.empty or match.iloc[0]["status"] != "ok":
        last = (done.stdout + done.stderr).strip().splitlines()[-1:] or ["no output"]
        why = match.iloc[0]["error"] if len(match) else f"the run wrote no row ({last[0][:120]})"
        return f"could not run: {str(why)[:160]}"
    return float(match.iloc[0]["normalized_score"])


def _verdict(row: dict, score: float, spread: float, here: str, kernels: str | None = None,
             tried: list[str] | None = None) -> str:
    """``exact`` (saying under which kernels where they were not this CPU's own); ``DIFFERENT``
    where the row ran wholly on this CPU model under kernels it was re-run with (it must repeat
    bit for bit); otherwise the difference against the seed spread, saying why it may differ."""
    recorded = float(row["normalized_score"])
    if score == recorded:
        return "exact" if kernels is None else f"exact (under ATEN_CPU_CAPABILITY={kernels.lower()}, the row's kernels)"
    kind = cpu_kind_of(str(row["machine"]))
    if " then " in kind:
        why = "the run resumed on another CPU kind"
    elif not FULL_KIND.fullmatch(kind):
        # VMs name a Zen 3 and a Zen 5 alike
        why = "the row does not record its kernels' instruction set" + (
            f"; not exact under {', '.join(tried)} either" if tried and len(tried) > 1 else "")
    elif kind == here or (kernels is not None and _model_and_capability(kind)[1] == kernels):
        return f"DIFFERENT on the same CPU kind ({score - recorded:+.4f}): should repeat bit for bit"
    else:
        why = "another CPU kind"
    inside = abs(score - recorded) <= max(spread, 1e-9)
    return f"{'within' if inside else 'OUTSIDE'} the seed spread ({score - recorded:+.3f} against {spread:.3f}; {why})"


def load_rows(path: Path) -> pd.DataFrame:
    """A results file or record, read strictly."""
    try:
        return read_results(path, strict=True)
    except ResultsError:
        raise
    except OSError as exc:
        raise ResultsError(f"cannot read {path}: {exc.strerror}") from None


def summary(reproductions: list[Reproduction]) -> dict[str, int]:
    """How many rows got each kind of verdict."""
    kinds = ["exact", "within", "OUTSIDE", "DIFFERENT", "could not run"]
    return {k: sum(r.verdict.startswith(k) for r in reproductions) for k in kinds}


