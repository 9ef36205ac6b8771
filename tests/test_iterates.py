"""The core's choice of the iterate it returns (final, tail average, best ranked by the reward
model on held-out expert data) and its decaying trust region: issue 29's remedies for the
walkers' late collapse, off by default."""

from __future__ import annotations

import logging

import numpy as np
import pytest
import torch

from ifo_bench.agent import resolve_agent
from ifo_bench_agents.adversarial import HOLDOUT_BLOCK, DiscriminatorConfig, split_holdout
from ifo_bench_agents.config import overridden
from ifo_bench_agents.iterates import IterateChoice
from ifo_bench_agents.networks import GaussianPolicy
from ifo_bench_agents.policy_optimization import trust_region
from test_agents import ENV_ID, context_for, needs_demos, rl_config


def _policy() -> GaussianPolicy:
    return GaussianPolicy(3, 2, [4], "tanh", 0.0, normalize_obs=False)


def _set_all(policy: GaussianPolicy, value: float) -> None:
    with torch.no_grad():
        for p in policy.parameters():
            p.fill_(value)


def _values(policy: GaussianPolicy) -> set[float]:
    return {float(v) for p in policy.parameters() for v in p.detach().reshape(-1)}


def test_the_tail_average_is_the_mean_of_the_iterates_after_the_tail_starts():
    choice, policy = IterateChoice("tail_average", tail_fraction=0.5, rank_window=1, budget=100), _policy()
    for steps in range(10, 101, 10):  # iterates 50, 60, ..., 100 are in the tail
        _set_all(policy, steps)
        choice.observe_update(policy, steps)
    assert _values(choice.returned(policy)) == {75.0}
    assert choice.describe() == "the average of the last 6 iterates"


def _ranked(gaps: list[float], window: int, tail_fraction: float = 0.5) -> tuple[IterateChoice, GaussianPolicy]:
    choice, policy = IterateChoice("best_ranked", tail_fraction, window, budget=len(gaps)), _policy()
    for steps, gap in enumerate(gaps, start=1):
        _set_all(policy, steps)  # the iterate that collected batch `steps`
        choice.observe_collector(policy, steps, {"imitation_gap": gap})
    return choice, policy


def test_best_ranked_returns_the_tail_iterate_with_the_smallest_windowed_gap():
    gaps = [0.0, 0.9, 0.9, 0.9, 0.5, 0.1, 0.6, 0.2, 0.3, 0.9]  # the tail: iterates 5-10
    choice, policy = _ranked(gaps, window=1)
    assert _values(choice.returned(policy)) == {6.0}  # 0.0 at iterate 1 is before the tail
    assert "at 6 env steps" in choice.describe()
    choice, policy = _ranked(gaps, window=3)  # windows ending at 5..10: 0.77, 0.5, 0.4, 0.3, 0.37, 0.47
    assert _values(choice.returned(policy)) == {8.0}


def test_best_ranked_needs_an_imitation_gap():
    choice = IterateChoice("best_ranked", 0.5, 1, budget=10)
    with pytest.raises(ValueError, match="holdout_fraction > 0"):
        choice.observe_collector(_policy(), 5, {"d_imitator_before": 0.5})


@pytest.mark.parametrize("returned_policy", ["tail_average", "best_ranked"])
def test_the_choice_resumes_from_its_state_as_if_never_stopped(returned_policy):
    rng = np.random.default_rng(0)
    gaps = rng.random(20).tolist()

    def run(stop_at: int | None):
        choice, policy = IterateChoice(returned_policy, 0.6, 3, budget=20), _policy()
        for steps, gap in enumerate(gaps, start=1):
            if steps == stop_at:
                state = choice.state_dict()
                choice = IterateChoice(returned_policy, 0.6, 3, budget=20)
                choice.load_state_dict(state)
            _set_all(policy, steps)
            choice.observe_collector(policy, steps, {"imitation_gap": gap})
            choice.observe_update(policy, steps)
        return _values(choice.returned(policy))

    assert run(stop_at=None) == run(stop_at=11)


def test_the_holdout_is_whole_blocks_the_same_on_every_call():
    expert = np.arange(1000 * 2, dtype=np.float32).reshape(1000, 2)
    trained, held = split_holdout(expert, 0.1)
    assert len(trained) == 900 and len(held) == 100
    held_rows = set(held[:, 0] // 2)
    assert held_rows == set(range(9 * HOLDOUT_BLOCK, 10 * HOLDOUT_BLOCK)) | set(range(19 * HOLDOUT_BLOCK, 1000))
    assert not held_rows & set(trained[:, 0] // 2)
    assert np.array_equal(split_holdout(expert, 0.1)[1], held)
    assert split_holdout(expert, 0.0)[0] is expert
    with pytest.raises(ValueError, match="too few to hold out"):
        split_holdout(expert[:60], 0.1)


def test_the_trust_region_decays_linearly_for_trpo_only():
    trpo = rl_config(max_kl=0.03, max_kl_final=0.003)
    assert trust_region(trpo, 0, 1000) == 0.03
    assert trust_region(trpo, 500, 1000) == pytest.approx(0.0165)
    assert trust_region(trpo, 1000, 1000) == pytest.approx(0.003)
    assert trust_region(rl_config(max_kl=0.03), 500, 1000) is None  # the constant max_kl
    # PPO has no trust region: a task's decay (a [state.rl] value) leaves the PPO variants as they were
    assert trust_region(rl_config(max_kl_final=0.003, algorithm="ppo"), 500, 1000) is None


def test_the_new_options_are_checked():
    with pytest.raises(ValueError, match="returned_policy must be one of"):
        rl_config(returned_policy="best")
    with pytest.raises(ValueError, match="max_kl_final must be > 0, not 0.0"):
        rl_config(max_kl_final=0.0)
    with pytest.raises(ValueError, match="tail_fraction"):
        rl_config(tail_fraction=0.0)
    with pytest.raises(ValueError, match="holdout_fraction"):
        DiscriminatorConfig(hidden=[8], activation="tanh", learning_rate=1e-3, updates_per_iteration=1,
                            batch_size=8, holdout_fraction=0.9)


@needs_demos
def test_a_run_decays_its_trust_region_and_returns_the_iterate_d_ranks_best(caplog):
    options = {"rl": {"max_kl_final": 0.001, "returned_policy": "best_ranked", "tail_fraction": 0.5,
                      "rank_window": 2},
               "adversarial": {"holdout_fraction": 0.1}}
    context = context_for(ENV_ID, budget=10_000)
    with overridden(options), caplog.at_level(logging.INFO, logger="test"):
        resolve_agent("gaifo").train(context)
    max_kls = [p["max_kl"] for p in context.progress]
    assert max_kls[0] == rl_config().max_kl and max_kls[0] > max_kls[-1] > 0.001 and len(max_kls) == 2
    assert all(np.isfinite(p["imitation_gap"]) for p in context.progress)
    assert any("returns the iterate at" in record.getMessage() for record in caplog.records)


@needs_demos
def test_best_ranked_without_held_out_expert_data_fails_with_what_to_set():
    with overridden({"rl": {"returned_policy": "best_ranked"}}), pytest.raises(ValueError, match="holdout_fraction"):
        resolve_agent("gaifo").train(context_for(ENV_ID, budget=10_000))
