"""The boundary between the harness (envs, budget, curve, score) and the agent's code.

:mod:`~ifo_bench.harness.core` holds what the harness owns, :mod:`~ifo_bench.harness.proxy`
the agent's view of it, :mod:`~ifo_bench.harness.server` the agent's process and the
messages' dispatch, :mod:`~ifo_bench.harness.wire` the pickle-free message format and
:mod:`~ifo_bench.harness.sandbox` the agent process's file restrictions.
"""
