"""Recompute with rliable the numbers that tests/test_aggregate.py holds (RLIABLE there), and ours.

    python -m venv /tmp/rl && . /tmp/rl/bin/activate && pip install torch==2.13.0 rliable "arch==8.0.0" -e .
    python scripts/rliable_crosscheck.py

rliable 1.2.0 pins arch<8, whose releases break on pandas 3 (deprecate_kwarg); arch 8.0.0 imports,
but then rliable's interval functions fail (arch refuses its random_state), so only the point
estimates are compared (ours and rliable's intervals come from different random streams anyway).
The matrices are the test's: runs x tasks drawn from numpy's default_rng(7).
"""

import numpy as np
from rliable import library, metrics

from ifo_bench.aggregate import iqm, probability_of_improvement, score_distribution

rng = np.random.default_rng(7)
X = rng.uniform(0, 1, (10, 4)).round(3)
Y = (rng.uniform(0, 1, (10, 4)) * 0.8).round(3)
Y[:, 3] = X[:, 3]
TAUS = np.linspace(0, 1, 11)


def by_task(matrix: np.ndarray) -> list[np.ndarray]:
    return [matrix[:, t] for t in range(matrix.shape[1])]


pairs = {
    "iqm_x": (metrics.aggregate_iqm(X), iqm(X)),
    "iqm_y": (metrics.aggregate_iqm(Y), iqm(Y)),
    "poi_xy": (metrics.probability_of_improvement(X, Y), probability_of_improvement(by_task(X), by_task(Y))),
    "poi_yx": (metrics.probability_of_improvement(Y, X), probability_of_improvement(by_task(Y), by_task(X))),
}
for name, (theirs, ours) in pairs.items():
    print(f"{name}: rliable {theirs!r}, ifo-bench {ours!r}, differ by {abs(theirs - ours):.1e}")
theirs = library.score_distributions(X, TAUS)
gap = np.abs(theirs - score_distribution(by_task(X), TAUS)).max()
print(f"profile_x: rliable {theirs.tolist()}, largest gap {gap:.1e}")
