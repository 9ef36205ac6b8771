"""Aggregation against rliable: the IQM, performance profiles and the probability of
improvement agree with rliable 1.2.0's point estimates; the intervals behave as intervals.

The expected numbers were computed with rliable 1.2.0 (``metrics.aggregate_iqm``,
``metrics.probability_of_improvement``, ``library.score_distributions``) on the matrices
below; ``python scripts/rliable_crosscheck.py`` recomputes them where rliable imports (it needs
``arch==8.0.0`` with pandas 3, against rliable's own pin): all equal ours to 1e-16 (2026-12-17).
"""

import numpy as np
import pandas as pd
import pytest

from ifo_bench.aggregate import (
    improvement_table,
    iqm,
    performance_profiles,
    probability_of_improvement,
    probability_of_improvement_ci,
    score_distribution,
    score_distribution_ci,
    stratified_bootstrap_ci,
)

# runs x tasks, as rliable takes them (x: numpy's default_rng(7), 3 decimals; y likewise x 0.8, its last task x's)
X = np.array([[0.625, 0.897, 0.776, 0.225], [0.3, 0.874, 0.005, 0.821], [0.797, 0.468, 0.303, 0.278],
              [0.255, 0.445, 0.505, 0.553], [0.996, 0.793, 0.622, 0.989], [0.215, 0.16, 0.613, 0.044],
              [0.036, 0.515, 0.466, 0.917], [0.629, 0.514, 0.497, 0.248], [0.012, 0.192, 0.692, 0.201],
              [0.37, 0.004, 0.83, 0.154]])
Y = np.array([[0.214, 0.704, 0.408, 0.225], [0.512, 0.593, 0.073, 0.821], [0.406, 0.697, 0.289, 0.278],
              [0.047, 0.31, 0.258, 0.553], [0.653, 0.304, 0.783, 0.989], [0.484, 0.51, 0.541, 0.044],
              [0.352, 0.192, 0.322, 0.917], [0.774, 0.172, 0.537, 0.248], [0.699, 0.53, 0.105, 0.201],
              [0.756, 0.723, 0.456, 0.154]])
RLIABLE = {"iqm_x": 0.45615000000000006, "iqm_y": 0.4272, "poi_xy": 0.52875, "poi_yx": 0.47125,
           "profile_x": [1.0, 0.875, 0.8, 0.625, 0.575, 0.475, 0.375, 0.25, 0.175, 0.075, 0.0]}
TAUS = np.linspace(0, 1, 11)


def by_task(matrix: np.ndarray) -> list[np.ndarray]:
    return [matrix[:, t] for t in range(matrix.shape[1])]


def test_point_estimates_are_rliables():
    assert iqm(X) == pytest.approx(RLIABLE["iqm_x"], abs=1e-12) and iqm(Y) == pytest.approx(RLIABLE["iqm_y"], abs=1e-12)
    assert probability_of_improvement(by_task(X), by_task(Y)) == pytest.approx(RLIABLE["poi_xy"], abs=1e-12)
    assert probability_of_improvement(by_task(Y), by_task(X)) == pytest.approx(RLIABLE["poi_yx"], abs=1e-12)
    np.testing.assert_allclose(score_distribution(by_task(X), TAUS), RLIABLE["profile_x"], atol=1e-12)


def test_probability_of_improvement_is_a_probability_between_two_agents():
    x, y = by_task(X), by_task(Y)
    assert probability_of_improvement(x, y) + probability_of_improvement(y, x) == pytest.approx(1.0)
    assert probability_of_improvement(x, x) == 0.5, "an agent against itself: ties count a half"
    assert probability_of_improvement([np.array([1.0, 2.0])], [np.array([0.0, 0.5])]) == 1.0
    point, low, high = probability_of_improvement_ci(x, y, reps=500)
    assert low <= point <= high and 0 <= low and high <= 1 and high - low > 0.05
    assert probability_of_improvement_ci(x, y, reps=500) == (point, low, high), "seeded: the same interval again"


def test_a_profile_falls_from_one_and_its_band_holds_it():
    profile, low, high = score_distribution_ci(by_task(X), TAUS, reps=500)
    assert profile[0] == 1.0 and profile[-1] == 0.0 and np.all(np.diff(profile) <= 0)
    assert np.all(low <= profile) and np.all(profile <= high)
    more = score_distribution_ci(by_task(np.tile(X, (4, 1))), TAUS, reps=500)  # 4x the runs: a narrower band
    assert np.mean(more[2] - more[1]) < np.mean(high - low)


def test_the_iqm_interval_narrows_with_more_runs():
    _, low, high = stratified_bootstrap_ci(by_task(X), reps=500)
    _, low4, high4 = stratified_bootstrap_ci(by_task(np.tile(X, (4, 1))), reps=500)
    assert high4 - low4 < high - low


def _frame(agent: str, matrix: np.ndarray, obs_type: str = "state") -> pd.DataFrame:
    rows = [{"agent": agent, "agent_version": "1", "obs_type": obs_type, "task": f"T{t}", "n_demos": 10, "seed": s,
             "status": "ok", "normalized_score": matrix[s, t]}
            for s in range(matrix.shape[0]) for t in range(matrix.shape[1])]
    return pd.DataFrame(rows)


def test_the_boards_tables_pair_agents_of_one_group_over_their_shared_tasks():
    frame = pd.concat([_frame("x", X), _frame("y", Y), _frame("z", X[:, :2]), _frame("p", X, "pixels")])
    table = improvement_table(frame, reps=200).set_index(["agent", "other"])
    assert table.loc[("x", "y"), "probability"] == pytest.approx(RLIABLE["poi_xy"])
    assert table.loc[("x", "z"), "tasks"] == 2 and table.loc[("x", "z"), "probability"] == 0.5
    assert ("x", "p") not in table.index, "a pixel agent is compared with pixel agents only"
    profiles = performance_profiles(frame, taus=TAUS, reps=200)
    x = profiles[(profiles["agent"] == "x") & (profiles["obs_type"] == "state")]
    np.testing.assert_allclose(x["fraction"], RLIABLE["profile_x"], atol=1e-12)
