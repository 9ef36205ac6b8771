"""Training throughput of the reference agents against raw stepping of the same env.

    pytest benchmarks/test_agent_throughput.py --benchmark-only [--agent-task Walker2D --agent-obs pixels]
        [--agent-steps 20480 --agent-rounds 3]

Each agent trains for ``--agent-steps`` env steps on the task's first 10 frozen demos (GAIL
with their actions), in this process, on one core; the group's baseline is the raw env's
stepping at the same step count. ``python benchmarks/agent_throughput.py`` also splits each
agent's time into phases and gives peak memory.
"""

from __future__ import annotations

import pytest

import ifo_bench
from agent_throughput import fresh_run, train
from env_speed import benchmark_stepping, random_actions

AGENTS = ["gaifo", "gail", "bco", "tcn"]


@pytest.mark.parametrize("name", ["raw env", *AGENTS])
def test_training_throughput(benchmark, request, name: str) -> None:
    options = request.config.getoption
    env_id = ifo_bench.get_env_id(options("--agent-task"), options("--agent-obs"))
    if name == "gail" and options("--agent-obs") == "pixels":
        pytest.skip("GAIL is not run on pixel tasks (as in the paper)")
    steps = options("--agent-steps")
    benchmark.group = f"training: {env_id}"
    benchmark.extra_info.update(baseline=name == "raw env", units=steps, unit="env steps")
    if name == "raw env":
        env = ifo_bench.make(env_id)
        benchmark_stepping(benchmark, env, random_actions(env, steps, seed=0), options("--agent-rounds"))
        env.close()
    else:
        context = benchmark.pedantic(train, setup=lambda: (fresh_run(name, env_id, steps, 10), {}),
                                     rounds=options("--agent-rounds"))
        assert context.steps_used <= steps
        benchmark.extra_info["units"] = context.steps_used  # an agent may stop short of its budget
