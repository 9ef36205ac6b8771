"""Evidence that a results row is as ``ifo-bench evaluate`` wrote it: a digest over the
row's cells and its learning curve's bytes, which ``evaluate`` (the sweep's process, never
the agent's: the agent cannot write the results, see docs/protocol.md) puts in the row's
``run_digest`` when it writes the row, and ``submit`` checks.

What it shows: a row edited after the run (a score, a flag, a commit), a row written by
hand or by another tool, and a curve changed, swapped or lost beside its row are refused.
What it cannot show: the digest has no secret (anyone can compute it with this module), so
a forger who uses it on purpose is caught only by re-running the row (``ifo-bench
reproduce``), as on a public board.

Cells are taken in canonical form (integers as integers, numbers to 12 significant
digits, flags as ``True``/``False``), so a row read and written again by ifo-bench (a
results file rewritten as rows are added, a submit) keeps its digest.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import subprocess
from pathlib import Path
from typing import Any

#: The row's column that holds the digest.
DIGEST_COLUMN = "run_digest"
#: A file that every commit whose ``evaluate`` writes digests has: rows made at such a commit
#: must carry one (rows of older commits are accepted on their curve, as before).
DIGEST_CODE = "ifo_bench/run_digest.py"
#: The digest's suffix when the run wrote a curve (so that a lost curve is told from an edit).
_WITH_CURVE = "+curve"

_INTEGER = ("n_demos", "seed", "env_steps", "budget", "eval_episodes", "resumes")
_NUMBER = ("wall_time_s", "mean_return", "std_return", "normalized_score", "train_wall_time_s")
_FLAG = ("uses_expert_actions", "uses_env_reward")
#: Columns added after digests were first written: a row leaves them out of its digest where
#: they are empty, so the digests of rows from before them stay as they were.
_ADDED_LATER = ("settings_sha256",)


def canonical(column: str, value: Any) -> str:
    """A cell as the digest sees it, the same whether it is the value ``evaluate`` holds or
    the text (or number) read back from the CSV."""
    if value is None or (isinstance(value, float) and math.isnan(value)) or value == "":
        return ""
    if column in _INTEGER:
        return str(int(float(value)))
    if column in _NUMBER:
        return format(float(value), ".12g")
    if column in _FLAG:
        return str(value if isinstance(value, str) else bool(value))
    return str(value)


def run_digest(row: dict[str, Any], curve: bytes | None) -> str:
    """The digest of ``row`` (every column of :data:`~ifo_bench.results.COLUMNS` but the
    digest's own) and its curve file's bytes (``None``: the run recorded no curve)."""
    from ifo_bench.results import COLUMNS

    cells = [[c, canonical(c, row.get(c))] for c in COLUMNS
             if c != DIGEST_COLUMN and not (c in _ADDED_LATER and canonical(c, row.get(c)) == "")]
    curve_part = "none" if curve is None else hashlib.sha256(curve).hexdigest()
    text = json.dumps({"row": cells, "curve": curve_part}, separators=(",", ":"))
    return "sha256:" + hashlib.sha256(text.encode()).hexdigest() + (_WITH_CURVE if curve is not None else "")


def digest_problem(row: dict[str, Any], curve_path: Path, checkout: Path | None = None) -> str | None:
    """Why ``row`` is refused as not being what ``evaluate`` wrote (``None``: it is).

    Args:
        row: a row as read from a results file.
        curve_path: where its learning curve is (or would be) beside the results file.
        checkout: the git checkout that says whether the row's commit writes digests
            (default: the current folder's).
    """
    curve = curve_path.read_bytes() if curve_path.is_file() else None
    recorded = str(row.get(DIGEST_COLUMN) or "")
    if not recorded:
        if commit_writes_digests(str(row.get("git_commit", "")), checkout) is False:
            return None  # made before digests existed: accepted as before (ifo-bench reproduce re-runs it)
        return ("it has no run_digest: rows are accepted as ifo-bench evaluate wrote them (the digest over the row "
                "and its curve), not written or edited by hand or by another tool; run it with ifo-bench evaluate")
    if recorded == run_digest(row, curve):
        return None
    if curve is None and recorded.endswith(_WITH_CURVE):
        return (f"its learning curve {curve_path.name} is missing beside the results file (it was there when "
                "ifo-bench evaluate wrote the row); put it back, or run the row again")
    return ("it is not as ifo-bench evaluate wrote it: the row or its learning curve was changed afterwards "
            "(its run_digest does not match); use the file evaluate wrote, or run the row again")


@functools.lru_cache(maxsize=256)
def commit_writes_digests(commit: str, checkout: Path | None = None) -> bool | None:
    """Whether ``commit``'s code writes run digests (``None``: unknown here, e.g. a commit
    this clone does not have, or no commit)."""
    if not commit or commit.endswith("-dirty"):
        return None
    try:
        found = subprocess.run(["git", "cat-file", "-e", f"{commit}:{DIGEST_CODE}"], cwd=checkout,
                               capture_output=True, timeout=10)
        known = subprocess.run(["git", "cat-file", "-e", f"{commit}^{{commit}}"], cwd=checkout,
                               capture_output=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    if known.returncode != 0:
        return None
    return found.returncode == 0
