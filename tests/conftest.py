import os
import sys

import gymnasium as gym
import pytest
import torch

sys.path.insert(0, os.path.dirname(__file__))

import ifo_bench  # noqa: E402
from shipped import SHIPPED_TASKS  # noqa: E402

TASKS = list(ifo_bench.TASKS)

# One intra-op thread, as every agent's training sets for itself: the tests' small networks
# only lose from more, and on a machine whose other core is busy two threads ran a probe's
# fit ~50x slower (66 s against 1.1 s).
torch.set_num_threads(1)


@pytest.fixture(params=TASKS)
def task(request) -> str:
    return request.param


@pytest.fixture(params=ifo_bench.ENV_IDS)
def any_env_id(request) -> str:
    return request.param


@pytest.fixture(params=SHIPPED_TASKS)
def shipped_task(request) -> str:
    return request.param


@pytest.fixture
def make_env():
    """``gym.make``, with every env it made closed when the test ends (passed or not)."""
    made: list[gym.Env] = []

    def make(env_id: str, **kwargs) -> gym.Env:
        env = gym.make(env_id, **kwargs)
        made.append(env)
        return env

    yield make
    for env in made:
        env.close()


@pytest.fixture(autouse=True, scope="session")
def _rows_name_a_clean_tree():
    """Rows made by tests name HEAD as if the checkout were clean: submit refuses rows of a
    dirty tree, and no test's outcome may depend on uncommitted work in the checkout it runs in."""
    from ifo_bench import evaluate

    real = evaluate.head_commit
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(evaluate, "head_commit", lambda: real().removesuffix("-dirty"))
        yield
