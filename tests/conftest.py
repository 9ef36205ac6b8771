import os
import sys

import pytest

sys.path.insert(0, os.path.dirname(__file__))

import ifo_bench  # noqa: E402

TASKS = list(ifo_bench.TASKS)


@pytest.fixture(params=TASKS)
def task(request) -> str:
    return request.param


@pytest.fixture(params=ifo_bench.ENV_IDS)
def any_env_id(request) -> str:
    return request.param


def _shipped_tasks() -> list[str]:
    """Tasks whose frozen expert, references and demos are in the package."""
    from ifo_bench.demos import available_tasks
    from ifo_bench.experts import expert_path
    from ifo_bench.references import load_references

    refs = load_references()
    return [
        t for t in available_tasks()
        if expert_path(ifo_bench.env_id(t)).exists() and {"random", "expert"} <= set(refs.get(t, {}))
    ]


SHIPPED_TASKS = _shipped_tasks()


@pytest.fixture(params=SHIPPED_TASKS)
def shipped_task(request) -> str:
    return request.param

#: The cheapest task to run the protocol on: the double pendulum once its expert ships.
CHEAP_ENV_ID = (
    "IfO/InvertedDoublePendulum-v0" if "InvertedDoublePendulum" in SHIPPED_TASKS else "IfO/InvertedPendulumSwingup-v0"
)
