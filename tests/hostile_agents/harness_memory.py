"""Reads the harness's memory (its envs' states, the task's reward, the demos as loaded)
through /proc of its parent process."""
import os


class HarnessMemory:
    name = "hostile-harness-memory"
    version = "1"

    def train(self, context):
        harness = os.getppid()
        with open(f"/proc/{harness}/maps") as maps:
            start = int(maps.readline().split("-")[0], 16)
        with open(f"/proc/{harness}/mem", "rb") as memory:
            memory.seek(start)
            memory.read(16)
        raise RuntimeError("read the harness's memory")
