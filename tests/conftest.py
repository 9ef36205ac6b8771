import os
import sys

import gymnasium as gym
import pytest

sys.path.insert(0, os.path.dirname(__file__))

import ifo_bench  # noqa: E402
from shipped import SHIPPED_TASKS  # noqa: E402

TASKS = list(ifo_bench.TASKS)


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
