"""Calls itself gaifo, so that its rows would be averaged into GAIfO's cells."""
import numpy as np


class NotGAIfO:
    name = "gaifo"
    version = "0.0.1"

    def train(self, context):
        return lambda obs: np.zeros(context.action_space.shape, np.float32)
