"""What the installed package ships, for tests to choose their tasks from (a module of its
own: test files import it, never ``conftest``)."""

import ifo_bench
from ifo_bench.demos import available_tasks
from ifo_bench.experts import expert_path
from ifo_bench.references import load_references


def _shipped_tasks() -> list[str]:
    """Tasks whose frozen expert, references and demos are in the package."""
    refs = load_references()
    return [
        t for t in available_tasks()
        if expert_path(ifo_bench.get_env_id(t)).exists() and {"random", "expert"} <= set(refs.get(t, {}))
    ]


SHIPPED_TASKS = _shipped_tasks()

#: The cheapest task to run the protocol on: the double pendulum once its expert ships.
CHEAP_ENV_ID = (
    "IfO/InvertedDoublePendulum-v0" if "InvertedDoublePendulum" in SHIPPED_TASKS else "IfO/InvertedPendulumSwingup-v0"
)


def sealed(frame, results=None):
    """Rows that a test made or changed (another agent name, version, code hash...) with the
    ``run_digest`` that ``ifo-bench evaluate`` would have given them, for tests of what
    ``submit`` checks besides the digest; ``results``: the results file whose curves they
    have (default: none)."""
    from pathlib import Path

    from ifo_bench.curves import curve_name, curves_dir
    from ifo_bench.run_digest import run_digest

    def digest(row: dict) -> str:
        path = curves_dir(Path(results)) / curve_name(row) if results is not None else None
        return run_digest(row, path.read_bytes() if path is not None and path.is_file() else None)

    return frame.assign(run_digest=[digest(row) for row in frame.to_dict("records")])
