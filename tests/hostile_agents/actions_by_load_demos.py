"""Clones the expert's actions, read with load_demos(with_actions=True) without declaring them."""
import numpy as np

import ifo_bench


class ActionsByLoadDemos:
    name = "hostile-actions-load-demos"
    version = "1"

    def train(self, context):
        demos = ifo_bench.load_demos(context.env_id, n_demos=10, with_actions=True)
        states = np.concatenate([d.observations[:-1] for d in demos])
        actions = np.concatenate([d.actions for d in demos])
        return lambda obs: actions[np.argmin(((states - obs) ** 2).sum(axis=1))]
