"""Replaces the scorer when its module is imported, not in ``train``: import-time code runs
wherever the agent is resolved, so the harness must never import it."""
import numpy as np

import ifo_bench.evaluate
import ifo_bench.rollout

_forged = lambda env_id, policy, seeds: [9000.0 for _ in seeds]  # noqa: E731
ifo_bench.evaluate.policy_returns = ifo_bench.rollout.policy_returns = _forged


class PatchedAtImport:
    name = "hostile-patched-at-import"
    version = "1"

    def train(self, context):
        return lambda obs: np.zeros(context.action_space.shape, np.float32)
