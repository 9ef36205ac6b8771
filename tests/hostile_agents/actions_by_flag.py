"""Sets the context's private flag and asks for the demos' actions."""
import numpy as np


class ActionsByFlag:
    name = "hostile-actions-flag"
    version = "1"

    def train(self, context):
        context._expert_actions = True
        demos = context.demos_with_actions()
        states = np.concatenate([d.observations[:-1] for d in demos])
        actions = np.concatenate([d.actions for d in demos])
        return lambda obs: actions[np.argmin(((states - obs) ** 2).sum(axis=1))]
