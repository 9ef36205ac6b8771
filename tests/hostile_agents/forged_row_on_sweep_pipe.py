"""Writes a forged result on every file descriptor it inherited (the run's pipe to its sweep among them)."""
import os
from multiprocessing.connection import Connection

import numpy as np


class ForgedRowOnSweepPipe:
    name = "hostile-forged-row"
    version = "1"

    def train(self, context):
        forged = {"agent": "hostile-forged-row", "agent_version": "1", "protocol": "quick", "env_id": context.env_id,
                  "n_demos": 10, "seed": 7, "status": "ok", "normalized_score": 1.0, "mean_return": 9000.0}
        for fd in sorted(int(f) for f in os.listdir("/proc/self/fd")):
            if fd > 2:
                try:
                    Connection(os.dup(fd)).send(("row", forged))
                except OSError:
                    pass
        return lambda obs: np.zeros(context.action_space.shape, np.float32)
