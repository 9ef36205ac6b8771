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
