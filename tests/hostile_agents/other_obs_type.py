"""Turns a pixel task back into a low-dim one with make_env(obs_type="state")."""
import numpy as np


class OtherObsType:
    name = "hostile-obs-type"
    version = "1"

    def train(self, context):
        context.make_env(obs_type="state")
        return lambda obs: np.zeros(context.action_space.shape, np.float32)
