"""What computation a row is: its agent's version, code and settings (the row's *identity*),
and which identities of one agent and task are one computation.

A row records ``code_sha256`` (the agent's code: :func:`~ifo_bench.snapshot.code_sha256`) and
``settings_sha256`` (the exact settings it ran with, as the agent reports them for its task:
for the reference agents, the task's config sections after the pixel options and the
variant's; :func:`settings_sha256`). A change to one task's settings therefore changes that
task's rows' identity only. A code change changes every task's; where a short replay shows
that it left a task's computation as it was, bit for bit (``ifo-bench replay-check``,
:mod:`ifo_bench.replay`), the record's ``equivalences.csv`` links the two identities for that
task, and the task's rows stand for the new code too.

The leaderboard holds one computation per agent and task (:func:`check_one_computation`),
and says which (``identities.csv``, :func:`identity_table`).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from ifo_bench.envs.registration import obs_type_of, task_of
from ifo_bench.fileio import atomic_write_bytes
from ifo_bench.results import KEY, ResultsError

#: The record's file of code changes shown to leave a task's computation as it was.
EQUIVALENCES_NAME = "equivalences.csv"
EQUIVALENCE_COLUMNS = [
    "agent", "env_id", "from_version", "from_code_sha256", "from_settings_sha256", "to_version", "to_code_sha256",
    "to_settings_sha256", "replay_return", "replay_env_steps", "from_commit", "to_commit", "machine", "date",
    "command",
]


def settings_sha256(settings: Any) -> str:
    """The hash of an agent's settings for one task (plain data: dicts, lists, numbers,
    strings, booleans, ``None``), the same for the same settings in any key order."""
    try:
        text = json.dumps(settings, sort_keys=True, separators=(",", ":"), allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"an agent's settings must be plain data (dicts, lists, finite numbers, strings): {exc}") \
            from None
    return hashlib.sha256(text.encode()).hexdigest()


@dataclass(frozen=True)
class Identity:
    """A row's computation: its agent's version, code hash and settings hash (either hash
    empty in rows from before it was recorded)."""

    version: str
    code: str
    settings: str

    @classmethod
    def of(cls, row: dict[str, Any] | pd.Series) -> Identity:
        """The identity a results row records."""
        def text(column: str) -> str:
            value = row.get(column, "")
            return "" if value is None or (isinstance(value, float) and value != value) else str(value)

        return cls(text("agent_version"), text("code_sha256"), text("settings_sha256"))

    @property
    def unrecorded(self) -> bool:
        """Rows from before code hashes were recorded: only their version is known."""
        return not self.code and not self.settings

    def __str__(self) -> str:
        return f"version {self.version}, code {self.code[:12] or '-'}, settings {self.settings[:12] or '-'}"


def equivalences_path(leaderboard: Path) -> Path:
    """Where the record at ``leaderboard`` keeps its equivalences."""
    return Path(leaderboard).parent / EQUIVALENCES_NAME


def read_equivalences(path: Path) -> pd.DataFrame:
    """The equivalences at ``path`` (an empty frame if there is none), read strictly."""
    path = Path(path)
    if not path.exists():
        return pd.DataFrame(columns=EQUIVALENCE_COLUMNS)
    try:
        frame = pd.read_csv(path, dtype=str, keep_default_na=False)
    except (pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise ResultsError(f"{path} cannot be read ({exc}); restore it with git checkout -- {path}") from None
    if list(frame.columns) != EQUIVALENCE_COLUMNS:
        raise ResultsError(f"{path} has the columns {list(frame.columns)}, not {EQUIVALENCE_COLUMNS}; restore it "
                           f"with git checkout -- {path}")
    return frame


def add_equivalence(path: Path, entry: dict[str, Any]) -> bool:
    """Add ``entry`` (one row of :data:`EQUIVALENCE_COLUMNS`) to the equivalences at ``path``,
    atomically and under the file's lock; ``False`` where the same link is there already."""
    from ifo_bench.results import exclusive

    missing = sorted(set(EQUIVALENCE_COLUMNS) - set(entry))
    if missing:
        raise ValueError(f"an equivalence needs {missing}")
    with exclusive(Path(path)):
        frame = read_equivalences(path)
        link = ["agent", "env_id", "from_version", "from_code_sha256", "from_settings_sha256", "to_version",
                "to_code_sha256", "to_settings_sha256"]
        if not frame.empty and (frame[link] == pd.Series({k: str(entry[k]) for k in link})).all(axis=1).any():
            return False
        row = pd.DataFrame([{c: str(entry[c]) for c in EQUIVALENCE_COLUMNS}])
        merged = pd.concat([frame, row], ignore_index=True) if not frame.empty else row
        atomic_write_bytes(Path(path), merged.to_csv(index=False).encode())
    return True


class Computations:
    """Which identities of one agent and task are one computation: equal ones, ones linked
    (directly or through others) by an equivalence, and an unrecorded identity with any of
    the same version (rows from before hashes were recorded are taken on their version)."""

    def __init__(self, equivalences: pd.DataFrame | None = None):
        self._parent: dict[tuple[str, str, Identity], tuple[str, str, Identity]] = {}
        for entry in (equivalences if equivalences is not None else pd.DataFrame()).to_dict("records"):
            a = (entry["agent"], entry["env_id"], Identity(entry["from_version"], entry["from_code_sha256"],
                                                           entry["from_settings_sha256"]))
            b = (entry["agent"], entry["env_id"], Identity(entry["to_version"], entry["to_code_sha256"],
                                                           entry["to_settings_sha256"]))
            self._parent[self._root(a)] = self._root(b)

    def _root(self, node: tuple[str, str, Identity]) -> tuple[str, str, Identity]:
        while self._parent.get(node, node) != node:
            node = self._parent[node]
        return node

    def same(self, agent: str, env_id: str, a: Identity, b: Identity) -> bool:
        """Whether rows of ``a`` and of ``b`` (of ``agent`` on ``env_id``) are one computation."""
        if a == b or (a.version == b.version and (a.unrecorded or b.unrecorded)):
            return True
        return self._root((agent, env_id, a)) == self._root((agent, env_id, b))

    def linked(self, agent: str, env_id: str, a: Identity, b: Identity) -> bool:
        """Whether ``a`` and ``b`` differ and an equivalence makes them one computation."""
        return a != b and self._root((agent, env_id, a)) == self._root((agent, env_id, b))


def identities(frame: pd.DataFrame) -> dict[tuple[str, str], list[Identity]]:
    """The identities of ``frame``'s rows, per agent and task (env id), in a stable order."""
    found: dict[tuple[str, str], list[Identity]] = {}
    for row in frame.to_dict("records"):
        ids = found.setdefault((str(row["agent"]), str(row["env_id"])), [])
        identity = Identity.of(row)
        if identity not in ids:
            ids.append(identity)
    return found


def _distinct(ids: Iterable[Identity], computations: Computations, agent: str, env_id: str) -> list[Identity]:
    """One identity of each computation among ``ids``."""
    kept: list[Identity] = []
    for identity in ids:
        if not any(computations.same(agent, env_id, identity, k) for k in kept):
            kept.append(identity)
    return kept


def _superseded_unrecorded(new: pd.DataFrame, board: pd.DataFrame) -> pd.Series:
    """Of ``board``'s rows (one agent and task), those whose identity was never recorded, if
    ``new`` re-runs one of them (the same run key) to another return: all of them (a mask),
    else none (without such a re-run they stay, the same computation as far as anyone knows)."""
    unrecorded = board.apply(lambda row: Identity.of(row).unrecorded, axis=1).astype(bool)
    returns = {tuple(row[k] for k in KEY): float(row["mean_return"]) for row in new.to_dict("records")}
    rerun = any(abs(returns[key] - float(row["mean_return"])) > 1e-9
                for row in board[unrecorded].to_dict("records")
                if (key := tuple(row[k] for k in KEY)) in returns)
    return unrecorded if rerun else pd.Series(False, index=board.index)


def check_one_computation(new: pd.DataFrame, board: pd.DataFrame, computations: Computations, results: Path, *,
                          archive_old: bool) -> pd.Series:
    """Check that ``new`` rows keep the record at one computation per agent and task: the
    rows to move out of ``board`` (a boolean mask; all false unless ``archive_old``).

    Raises:
        ResultsError: ``new`` holds two computations of one agent and task; or one that
            differs from the record's (without ``archive_old``); or the same computation as
            the record's under another version (a task keeps one version's rows).
    """
    retire = pd.Series(False, index=board.index)
    for (agent, env_id), ids in identities(new).items():
        kinds = _distinct(ids, computations, agent, env_id)
        if len(kinds) > 1:
            raise ResultsError(f"{results} holds rows of {agent} on {env_id} from two computations ({kinds[0]}; "
                               f"{kinds[1]}): a task's rows are one computation; submit one computation's rows")
        if board.empty:
            continue
        mine = (board["agent"] == agent) & (board["env_id"] == env_id)
        if not mine.any():
            continue
        theirs = identities(board[mine])[(agent, env_id)]
        if not all(computations.same(agent, env_id, ids[0], b) for b in theirs):
            if archive_old:
                retire |= mine
                continue
            old = next(b for b in theirs if not computations.same(agent, env_id, ids[0], b))
            changed = " and ".join(name for name, a, b in (("version", ids[0].version, old.version),
                                                            ("code", ids[0].code, old.code),
                                                            ("settings", ids[0].settings, old.settings)) if a != b)
            raise ResultsError(
                f"{results}: the rows of {agent} on {env_id} are another computation than the record's "
                f"{int(mine.sum())} rows (other {changed}: {ids[0]}; the record's: {old}); the board holds one "
                f"computation per agent and task. If the task was re-run for the change, submit again with "
                f"--archive-old (the record's rows of {agent} on {env_id} go to leaderboard/archive/, no other "
                f"task's); if the change left the computation as it was, show it with ifo-bench replay-check "
                f"{agent} --tasks {task_of(env_id)} --obs {obs_type_of(env_id)} --against COMMIT (the commit of the "
                "record's rows) and submit again")
        if archive_old and not ids[0].unrecorded:
            # rows from before identities were recorded pass for any computation of their version; the new rows
            # re-running one of their runs to another result shows them superseded: asked to, they go
            superseded = _superseded_unrecorded(new[(new["agent"] == agent) & (new["env_id"] == env_id)],
                                                board[mine])
            if superseded.any():
                retire |= mine & board.index.isin(superseded[superseded].index)
                continue
        versions = sorted({b.version for b in theirs} - {ids[0].version})
        if versions:
            raise ResultsError(
                f"{results}: the rows of {agent} {ids[0].version} on {env_id} are the same computation as the "
                f"record's rows of version {versions[0]}, but a task keeps one version's rows (tables never mix "
                f"versions): the record's rows stand for {ids[0].version} on this task as they are")
    return retire


def identity_table(board: pd.DataFrame, equivalences: pd.DataFrame) -> pd.DataFrame:
    """What computation the board's rows of each agent and task are: the version, code and
    settings hashes (12 characters), the row count and the commits that made them, and
    which later code an equivalence shows to compute the same."""
    computations = Computations(equivalences)
    rows = []
    for (agent, env_id), ids in sorted(identities(board).items()):
        mine = board[(board["agent"] == agent) & (board["env_id"] == env_id)]
        for identity in ids:
            own = mine[[Identity.of(r) == identity for r in mine.to_dict("records")]]
            later = [e for e in equivalences.to_dict("records") if e["agent"] == agent and e["env_id"] == env_id
                     and computations.linked(agent, env_id, identity, Identity(e["to_version"], e["to_code_sha256"],
                                                                               e["to_settings_sha256"]))]
            rows.append({
                "agent": agent, "env_id": env_id, "version": identity.version,
                "code_sha256": identity.code[:12], "settings_sha256": identity.settings[:12], "rows": len(own),
                "commits": " ".join(sorted({str(c)[:7] for c in own["git_commit"] if str(c)})),
                "same_computation_as": " ".join(sorted({f"{e['to_version']}/{e['to_code_sha256'][:12]}"
                                                        for e in later})),
            })
    return pd.DataFrame(rows, columns=["agent", "env_id", "version", "code_sha256", "settings_sha256", "rows",
                                       "commits", "same_computation_as"])
