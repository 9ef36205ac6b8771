"""Where an agent's wall-clock time goes: simulation, policy, reward model (e.g. discriminator)."""

from __future__ import annotations

import time
from collections import defaultdict
from contextlib import contextmanager


class PhaseTimer:
    """Accumulates seconds per named phase: ``with timer("simulation"): ...``."""

    def __init__(self):
        self.seconds: dict[str, float] = defaultdict(float)

    @contextmanager
    def __call__(self, phase: str):
        start = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[phase] += time.perf_counter() - start

    def summary(self) -> dict[str, float]:
        return {f"time_{phase}_s": round(seconds, 3) for phase, seconds in sorted(self.seconds.items())}
