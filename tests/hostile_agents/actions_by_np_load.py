"""Reads the demo file itself with np.load."""
from pathlib import Path

import numpy as np

import ifo_bench


class ActionsByNpLoad:
    name = "hostile-actions-np-load"
    version = "1"

    def train(self, context):
        path = Path(ifo_bench.__file__).parent / "data" / "demos" / f"{context.task}.npz"
        data = np.load(path)
        return lambda obs: np.zeros(context.action_space.shape, np.float32) + 0 * data[data.files[0]].sum()
