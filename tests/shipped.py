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
