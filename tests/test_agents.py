"""The reference agents: their parts (shapes, losses, one update), a single short run of
every agent, reproducibility, and (slow) that each one learns on a pendulum task."""

from __future__ import annotations

import logging

import numpy as np
import pytest
import torch
from torch.distributions import Normal, kl_divergence

import ifo_bench
from ifo_bench.agent import TrainContext, resolve_agent
from ifo_bench.demos import load_demos
from ifo_bench.envs.registration import task_of
from ifo_bench.rollout import policy_returns
from ifo_bench_agents import config as config_module
from ifo_bench_agents.adversarial import AdversarialReward, Discriminator, DiscriminatorConfig, discriminator_loss
from ifo_bench_agents.bco import BCOConfig, _Experience, _explore, infer_actions, transition_inputs
from ifo_bench_agents.config import overridden, section, task_config
from ifo_bench_agents.networks import DeterministicPolicy, GaussianPolicy, PolicyMean
from ifo_bench_agents.off_policy import EnvActor, InverseActionConfig, SACConfig, SoftActorCritic
from ifo_bench_agents.policy_optimization import (
    PolicyOptimizer,
    ReturnScaler,
    RLConfig,
    conjugate_gradient,
    gae,
    gaussian_fisher_product,
    kl_hessian_product,
)
from ifo_bench_agents.sampling import Batch, Sampler
from ifo_bench_agents.supervised import ClippedOutput, Regressor
from ifo_bench_agents.tcn import TCNConfig, TimeAlignedReward, fit_embedding, sample_triplets
from ifo_bench_agents.timing import PhaseTimer
from shipped import SHIPPED_TASKS

REFERENCE_AGENTS = ["gaifo", "gail", "bco", "bco-alpha", "tcn", "gaifo-ppo", "gail-ppo", "gaifo-norm", "dacfo"]
ENV_ID = "IfO/InvertedDoublePendulum-v0"
TASK = "InvertedDoublePendulum"
OBS_DIM = 9  # the double pendulum's (test_envs checks the spaces)
needs_demos = pytest.mark.skipif(TASK not in SHIPPED_TASKS, reason="the double-pendulum demos are not shipped")


def context_for(env_id: str, budget: int, seed: int = 0, n_demos: int = 5, expert_actions: bool = False):
    return TrainContext(env_id=env_id, demos=load_demos(env_id, n_demos=n_demos), seed=seed, budget=budget,
                        logger=logging.getLogger("test"), expert_actions=expert_actions)


def rl_config(**overrides) -> RLConfig:
    return section(task_config(TASK), "rl", RLConfig, **overrides)


# ------------------------------------------------------------------ parts
def test_every_task_has_a_complete_config_for_every_agent():
    for task in ifo_bench.TASKS:
        config = task_config(task)
        section(config, "rl", RLConfig)
        section(config, "adversarial", DiscriminatorConfig)
        section(config, "bco", BCOConfig)
        section(config, "tcn", TCNConfig)
        section(config, "sac", SACConfig)
        section(config, "dac", DiscriminatorConfig)
        section(config, "idm", InverseActionConfig)
        pixels = task_config(task, "pixels")  # the pixel agents' sections, with the file's [pixels.*] options
        section(pixels, "rl", RLConfig)
        section(pixels, "adversarial", DiscriminatorConfig)
        section(pixels, "bco", BCOConfig)
        section(pixels, "tcn", TCNConfig)


def test_variants_apply_their_options_over_the_paper_defaults():
    config = task_config(TASK)
    paper, ppo = section(config, "rl", RLConfig), section(config, "rl", RLConfig, variant="ppo")
    assert (paper.algorithm, paper.normalize_obs) == ("trpo", False)
    assert (ppo.algorithm, ppo.normalize_obs) == ("ppo", True)
    assert section(config, "adversarial", DiscriminatorConfig, variant="ppo").normalize_inputs
    assert ppo.gamma == paper.gamma  # everything else is the same
    norm = section(config, "rl", RLConfig, variant="norm")
    assert (norm.algorithm, norm.normalize_obs) == ("trpo", True)
    assert section(config, "adversarial", DiscriminatorConfig, variant="norm").normalize_inputs
    with pytest.raises(ValueError, match="no \\[variants.nope\\]"):
        section(config, "rl", RLConfig, variant="nope")


def test_config_errors_are_clear():
    with pytest.raises(ValueError, match="unknown keys"):
        rl_config(learning_rat=1.0)
    with pytest.raises(ValueError, match="obs_type must be 'state' or 'pixels'"):
        task_config("Hopper", "depth")
    with pytest.raises(ValueError, match="trpo"):
        rl_config(algorithm="sgd")
    with pytest.raises(ValueError, match=r"steps_per_iteration \(1001\) must be a multiple of n_envs \(5\)"):
        rl_config(steps_per_iteration=1001, n_envs=5)


def test_state_and_pixel_options_apply_to_their_own_variant_only(tmp_path, monkeypatch):
    monkeypatch.setattr(config_module, "CONFIG_DIR", tmp_path)
    (tmp_path / "Toy.toml").write_text("[rl]\nmax_kl = 0.01\ngamma = 0.99\n[tcn]\nmargin = 1.0\n"
                                       "[state.rl]\nmax_kl_final = 0.001\n[pixels.rl]\ngamma = 0.9\n")
    assert task_config("Toy", "state") == {"rl": {"max_kl": 0.01, "gamma": 0.99, "max_kl_final": 0.001},
                                           "tcn": {"margin": 1.0}}
    assert task_config("Toy", "pixels") == {"rl": {"max_kl": 0.01, "gamma": 0.9}, "tcn": {"margin": 1.0}}
    (tmp_path / "Toy.toml").write_text("[rl]\nmax_kl = 0.01\n[state.rll]\nmax_kl = 0.1\n[pixels.rl]\n")
    for obs_type in ("state", "pixels"):  # a typo in either table fails whichever variant is built
        with pytest.raises(ValueError, match=r"Toy.toml: \[state.rll\] names no section of the file; sections: \['rl"):
            task_config("Toy", obs_type)
    (tmp_path / "Toy.toml").write_text("[rl]\nmax_kl = 0.01\n[state.rl]\nmax_kl = 0.1\n")
    with pytest.raises(ValueError, match=r"no \[pixels.\*\] sections"):
        task_config("Toy", "pixels")
    assert task_config("Toy")["rl"] == {"max_kl": 0.1}


def test_config_overrides_apply_within_the_block_only():
    shipped = rl_config()
    with overridden({"rl": {"max_kl": 0.123, "normalize_rewards": True}}):
        tuned = rl_config()
        assert (tuned.max_kl, tuned.normalize_rewards, tuned.gamma) == (0.123, True, shipped.gamma)
        with overridden({"nope": {"x": 1}}), pytest.raises(ValueError, match="unknown config section"):
            task_config(TASK)
    assert rl_config() == shipped


def test_return_scaler_divides_by_the_std_of_the_discounted_return_and_resets_at_episode_ends():
    rewards = np.ones((4, 2), np.float32)
    ends = np.zeros((4, 2), bool)
    ends[1, 0] = True  # env 0's episode ends after its second step
    scaler = ReturnScaler(2, gamma=0.5, clip=10.0)
    scaled = scaler(rewards, ends)
    discounted = np.array([[1, 1], [1.5, 1.5], [1, 1.75], [1.5, 1.875]])  # env 0 restarts at step 2
    assert np.allclose(scaler.stats.mean[0], discounted.mean(), atol=1e-4)
    assert np.allclose(scaled, rewards / discounted.std(), rtol=1e-3)
    assert np.array_equal(scaler.returns, [1.5, 1.875])  # carried into the next batch
    assert np.all(ReturnScaler(1, 0.9, clip=2.0)(np.array([[1.0], [-1e6]], np.float32), np.zeros((2, 1), bool)) >= -2.0)


def test_gaussian_policy_shapes_and_deterministic_policy():
    policy = GaussianPolicy(5, 2, [16, 16], "tanh", log_std_init=-0.5, normalize_obs=True)
    obs = torch.randn(7, 5)
    assert policy.mean_action(obs).shape == (7, 2)
    assert policy.log_prob(obs, torch.zeros(7, 2)).shape == (7,)
    with torch.no_grad():
        policy.mean_net[-1].bias.fill_(5.0)  # far outside the bounds
    act = DeterministicPolicy(PolicyMean(policy))(np.zeros(5, np.float32))
    assert act.shape == (2,) and act.dtype == np.float32 and np.all(act == 1.0)


def test_gae_bootstraps_truncation_not_termination_and_cuts_at_episode_ends():
    rewards = np.array([[1.0], [1.0], [1.0]], np.float32)
    values = np.zeros((3, 1), np.float32)
    next_values = np.full((3, 1), 10.0, np.float32)
    terminated = np.array([[0.0], [1.0], [0.0]], np.float32)
    done = np.array([[0.0], [1.0], [1.0]], np.float32)  # ends: terminal at 1, truncated at 2
    adv = gae(rewards, values, next_values, terminated, done, gamma=0.5, lam=1.0)
    assert adv[2, 0] == pytest.approx(1 + 0.5 * 10)  # truncated: bootstrapped
    assert adv[1, 0] == pytest.approx(1.0)  # terminated: no bootstrap
    assert adv[0, 0] == pytest.approx(1 + 0.5 * 10 + 0.5 * adv[1, 0])  # cut: step 2 does not leak in


def test_conjugate_gradient_solves_a_spd_system():
    rng = np.random.default_rng(0)
    m = torch.as_tensor(rng.standard_normal((6, 6)))
    a = m @ m.T + 6 * torch.eye(6, dtype=torch.float64)
    b = torch.as_tensor(rng.standard_normal(6))
    x = conjugate_gradient(lambda v: a @ v, b, iters=20)
    assert torch.allclose(a @ x, b, atol=1e-6)


def _batch(seed=0, steps=200):
    envs = [ifo_bench.make(ENV_ID) for _ in range(2)]
    try:
        policy = GaussianPolicy(envs[0].observation_space.shape[0], 1, [16], "tanh", 0.0, False)
        return Sampler(envs, seed, PhaseTimer()).collect(policy, steps), policy
    finally:
        for env in envs:
            env.close()


def test_sampler_keeps_true_next_states_and_time_indices():
    batch, _ = _batch()
    assert batch.obs.shape == batch.next_obs.shape == (200, 2, OBS_DIM)
    assert batch.terminated.any()  # a random-ish double pendulum falls within 100 steps
    cont = ~batch.done[:-1]
    assert np.array_equal(batch.next_obs[:-1][cont], batch.obs[1:][cont])  # s' is the next s inside episodes
    assert np.all(batch.timesteps[1:][cont] == batch.timesteps[:-1][cont] + 1)
    assert np.all(batch.timesteps[1:][batch.done[:-1]] == 0)  # a new episode starts at t = 0
    assert batch.done[-1].all()  # the batch end cuts running episodes
    assert np.array_equal(batch.episode_ends[:-1], batch.done[:-1])
    assert np.array_equal(batch.episode_ends[-1], batch.done[-1] & ~batch.cut)
    assert batch.cut.any()  # some episode was running when the batch ended


@pytest.mark.parametrize("algorithm", ["trpo", "ppo"])
def test_one_policy_update_respects_the_trust_region_and_raises_the_surrogate(algorithm):
    batch, _ = _batch()
    cfg = rl_config(algorithm=algorithm, policy_hidden=[16], value_hidden=[16], n_envs=2, steps_per_iteration=400)
    optimizer = PolicyOptimizer(OBS_DIM, 1, cfg)
    rewards = -np.abs(batch.flat("actions")[:, 0]).reshape(batch.env_rewards.shape)  # prefer small actions
    before = [p.clone() for p in optimizer.policy.parameters()]
    logs = optimizer.update(batch, rewards, torch.Generator().manual_seed(0))
    assert any(not torch.equal(a, b) for a, b in zip(before, optimizer.policy.parameters(), strict=True))
    assert logs["kl"] <= (1.5 * cfg.max_kl if algorithm == "trpo" else 0.1)
    if algorithm == "trpo":
        assert logs["surrogate_gain"] > 0


def test_discriminator_learns_expert_toward_0_and_rewards_expert_like_data():
    cfg = DiscriminatorConfig(hidden=[32], activation="tanh", learning_rate=1e-2, updates_per_iteration=1,
                              batch_size=64)
    gen = torch.Generator().manual_seed(0)
    expert, imitator = torch.randn(256, 4, generator=gen) + 2.0, torch.randn(256, 4, generator=gen) - 2.0
    model = Discriminator(4, cfg)
    optimizer = torch.optim.Adam(model.net.parameters(), lr=cfg.learning_rate)
    first, _ = discriminator_loss(model, expert, imitator, cfg)
    for _ in range(100):
        loss, logs = discriminator_loss(model, expert, imitator, cfg)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    assert float(loss.detach()) < float(first.detach()) / 5
    assert logs["d_expert"] < 0.1 and logs["d_imitator"] > 0.9
    reward = torch.nn.functional.softplus(-model.logits(torch.cat([expert[:5], imitator[:5]])))  # -log D
    assert reward[:5].min() > reward[5:].max()
    penalized, _ = discriminator_loss(
        model, expert, imitator, DiscriminatorConfig(**{**cfg.__dict__, "gradient_penalty": 10.0})
    )
    assert float(penalized.detach()) > float(loss.detach())


def test_discriminator_normalization_counts_expert_and_imitator_data_alike():
    cfg = DiscriminatorConfig(hidden=[8], activation="tanh", learning_rate=1e-3, updates_per_iteration=1,
                              batch_size=32, normalize_inputs=True)
    batch, _ = _batch(steps=100)
    features = lambda b: np.hstack([b.flat("obs"), b.flat("next_obs")])  # noqa: E731
    imitator = features(batch)
    expert = imitator + 50.0  # far from the imitator's data in every feature
    reward = AdversarialReward(expert, features, cfg, seed=0)
    assert torch.equal(reward.model.norm.mean, torch.zeros_like(reward.model.norm.mean))  # nothing seen yet
    logs = reward.update(batch)
    mean = reward.model.norm.mean.numpy()
    # equal parts of both: the mean lies halfway, not at the expert's (as expert-only statistics would)
    assert np.allclose(mean, (imitator.mean(0) + expert.mean(0)) / 2, atol=1.0)
    assert float(reward.model.norm.count) == pytest.approx(2 * len(imitator), rel=1e-6)
    assert 0.0 <= logs["d_imitator_before"] <= 1.0 and "d_loss" in logs


def test_discriminator_updates_every_kth_iteration_and_always_reports_its_score_before():
    cfg = DiscriminatorConfig(hidden=[8], activation="tanh", learning_rate=1e-2, updates_per_iteration=2,
                              batch_size=32, update_every=3)
    batch, _ = _batch(steps=50)
    features = lambda b: np.hstack([b.flat("obs"), b.flat("next_obs")])  # noqa: E731
    reward = AdversarialReward(features(batch) + 1.0, features, cfg, seed=0)
    updated = []
    for _ in range(6):
        before = [p.clone() for p in reward.model.parameters()]
        logs = reward.update(batch)
        updated.append(any(not torch.equal(a, b) for a, b in zip(before, reward.model.parameters(), strict=True)))
        assert "d_imitator_before" in logs and "d_expert_before" in logs
        assert ("d_loss" in logs) == updated[-1]
    assert updated == [True, False, False, True, False, False]


def _transitions_batch(obs: np.ndarray, next_obs: np.ndarray) -> Batch:
    """A one-env batch holding the given transitions (for reward models that read s and s')."""
    t = len(obs)
    return Batch(obs=obs[:, None], actions=np.zeros((t, 1, 1), np.float32), next_obs=next_obs[:, None],
                 env_rewards=np.zeros((t, 1), np.float32), terminated=np.zeros((t, 1), bool),
                 truncated=np.zeros((t, 1), bool), timesteps=np.zeros((t, 1), np.int64))


def test_the_adversarial_reward_is_positive_and_ranks_expert_like_transitions_first():
    # the paper's reward is -log D(s, s') with D = P(imitator): positive, and highest where the
    # discriminator takes the data for the expert's (log D would be negative and reversed)
    cfg = DiscriminatorConfig(hidden=[32], activation="tanh", learning_rate=1e-2, updates_per_iteration=5,
                              batch_size=128)
    rng = np.random.default_rng(0)
    expert_s = rng.normal(1.0, 0.3, (512, 3)).astype(np.float32)
    imitator_s = rng.normal(-1.0, 0.3, (512, 3)).astype(np.float32)
    from ifo_bench_agents.adversarial import transitions

    reward = AdversarialReward(np.hstack([expert_s, expert_s + 0.1]), transitions, cfg, seed=0)
    imitator = _transitions_batch(imitator_s, imitator_s + 0.1)
    for _ in range(20):
        reward.update(imitator)
    expert_like = reward.rewards(_transitions_batch(expert_s[:64], expert_s[:64] + 0.1))
    imitator_like = reward.rewards(_transitions_batch(imitator_s[:64], imitator_s[:64] + 0.1))
    assert expert_like.shape == (64, 1)
    assert (expert_like > 0).all() and (imitator_like > 0).all()
    assert expert_like.min() > imitator_like.max()


@pytest.mark.parametrize("algorithm", ["trpo", "ppo"])
def test_a_policy_update_makes_the_better_actions_more_likely(algorithm):
    batch, _ = _batch()
    cfg = rl_config(algorithm=algorithm, policy_hidden=[16], value_hidden=[16], n_envs=2, steps_per_iteration=400,
                    gamma=0.0, gae_lambda=0.0, normalize_rewards=False)  # advantage = reward - V(s): per action
    optimizer = PolicyOptimizer(OBS_DIM, 1, cfg)
    actions = batch.flat("actions")
    rewards = -np.abs(actions[:, 0]).reshape(batch.env_rewards.shape)  # small forces are better
    obs, acts = torch.as_tensor(batch.flat("obs")), torch.as_tensor(actions)
    best, worst = np.argsort(rewards.reshape(-1))[-40:], np.argsort(rewards.reshape(-1))[:40]
    with torch.no_grad():
        before = optimizer.policy.log_prob(obs, acts)
    optimizer.update(batch, rewards, torch.Generator().manual_seed(0))
    with torch.no_grad():
        change = optimizer.policy.log_prob(obs, acts) - before
    assert change[best].mean() > change[worst].mean()


@pytest.mark.parametrize("obs_shape, normalize_obs", [((OBS_DIM,), False), ((OBS_DIM,), True), ((4, 64, 64), False)])
def test_the_analytic_fisher_product_equals_the_kl_hessian_product(obs_shape, normalize_obs):
    torch.manual_seed(0)
    policy = GaussianPolicy(obs_shape, 2, [16], "tanh", -0.5, normalize_obs)
    obs = torch.rand(64, *obs_shape) * 3
    if normalize_obs:
        policy.obs_norm.update(obs.numpy() + 1.0)  # statistics that are not the identity
    with torch.no_grad():
        old = policy.distribution(obs)
        old = Normal(old.mean.clone(), old.stddev.clone())
    kl = kl_divergence(old, policy.distribution(obs)).sum(-1).mean()
    params = list(policy.parameters())
    hessian, analytic = kl_hessian_product(kl, params, 0.1), gaussian_fisher_product(policy, obs, 0.1)
    for v in torch.randn(3, sum(p.numel() for p in params), generator=torch.Generator().manual_seed(1)):
        expected = hessian(v)
        assert torch.allclose(analytic(v), expected, rtol=1e-4, atol=1e-6 * float(expected.abs().max()))


def test_the_fisher_product_option_is_checked():
    with pytest.raises(ValueError, match="fisher_product must be 'autograd' or 'analytic'"):
        rl_config(fisher_product="exact")


def test_a_trpo_step_that_would_overshoot_the_kl_limit_is_cut_back():
    batch, _ = _batch()
    # a large limit: the quadratic model of the KL under-estimates the real one (the std's
    # KL grows faster than quadratically), so the full step overshoots and must be halved
    cfg = rl_config(policy_hidden=[16], value_hidden=[16], n_envs=2, steps_per_iteration=400, max_kl=2.0)
    optimizer = PolicyOptimizer(OBS_DIM, 1, cfg)
    rewards = -np.abs(batch.flat("actions")[:, 0]).reshape(batch.env_rewards.shape)  # prefer small actions
    logs = optimizer.update(batch, rewards, torch.Generator().manual_seed(0))
    assert 0 < logs["step_fraction"] < 1
    assert logs["kl"] <= 1.5 * cfg.max_kl


def test_bco_infers_the_recorded_expert_actions_from_state_transitions(make_env):
    # the swing-up: random exploration covers the demos' states and the expert's forces vary
    env_id = "IfO/InvertedPendulumSwingup-v0"
    env = make_env(env_id)
    experience = _Experience()
    rng = np.random.default_rng(0)
    _explore(env, lambda obs: rng.uniform(-1, 1, 1).astype(np.float32), 20_000, 0, experience, PhaseTimer())
    states, actions, next_states = experience.arrays()
    torch.manual_seed(0)
    inverse = Regressor(2 * states.shape[1], 1, [64, 64], "relu")
    x = transition_inputs(states, next_states)
    inverse.set_input_statistics(x)
    inverse.fit(x, actions, 30, 256, 1e-3, torch.Generator().manual_seed(0))
    demo = load_demos(env_id, n_demos=1, with_actions=True)[0]
    inferred = infer_actions(inverse, demo.observations[:-1], demo.observations[1:])
    recorded = np.clip(demo.actions, -1, 1)
    # measured: 0.84 (inferring from (s', s) instead gives about -0.4)
    assert np.corrcoef(inferred[:, 0], recorded[:, 0])[0, 1] > 0.6


def test_triplets_respect_the_windows():
    cfg = section(task_config(TASK), "tcn", TCNConfig)
    lengths = np.array([100, 60, 1000])
    demo, anchor, positive, negative = sample_triplets(lengths, cfg, np.random.default_rng(0), 5000)
    assert np.all(np.abs(positive - anchor) <= cfg.positive_window)
    assert np.all(np.abs(negative - anchor) >= cfg.negative_gap)
    assert np.all((negative < lengths[demo]) & (positive < lengths[demo]) & (anchor < lengths[demo]))


@needs_demos
def test_tcn_embedding_learns_and_the_demo_state_at_t_scores_best():
    demos = load_demos(ENV_ID, n_demos=5)
    cfg = section(task_config(TASK), "tcn", TCNConfig, training_steps=300)
    embedding, losses = fit_embedding(demos, cfg, seed=0)
    assert np.mean(losses[-30:]) < np.mean(losses[:30])
    reward = TimeAlignedReward(embedding, demos, cfg)
    batch, _ = _batch(steps=50)
    batch.next_obs[:] = demos[0].observations[np.minimum(batch.timesteps + 1, len(demos[0].observations) - 1)]
    on_demo = reward.rewards(batch)
    batch.next_obs[:] += 1.0
    assert on_demo.mean() > reward.rewards(batch).mean()


def test_inverse_dynamics_regressor_recovers_a_linear_model():
    rng = np.random.default_rng(0)
    s, a = rng.standard_normal((2000, 3)), rng.uniform(-1, 1, (2000, 1))
    s_next = s + 0.5 * a
    model = Regressor(6, 1, [32], "relu")
    x = np.hstack([s, s_next])
    model.set_input_statistics(x)
    loss = model.fit(x, a, epochs=80, batch_size=128, learning_rate=1e-3, generator=torch.Generator().manual_seed(0))
    assert loss < 1e-3


# ------------------------------------------------------------------ whole agents
def test_reference_agents_are_registered():
    from ifo_bench.agent import registered_agents

    assert set(REFERENCE_AGENTS) <= set(registered_agents())
    assert resolve_agent("gail").uses_expert_actions
    assert not getattr(resolve_agent("gaifo"), "uses_expert_actions", False)


#: BCO(alpha)'s rounds must fit: 5,000 steps of exploration, then rounds of 1,000 (it refuses a budget without);
#: DACfO's warm-up of 10,000 steps would take the whole budget, and its updates at full size a minute;
#: TCN's embedding fit (3,000 triplet steps, most of the test's time) a tenth: its learning has tests of its own
TINY_BUDGET_OPTIONS = {"bco-alpha": {"bco": {"pre_demo_steps": 5_000}},
                       "dacfo": {"sac": {"learning_starts": 8_000, "hidden": [32, 32], "gradient_steps": 1}},
                       "tcn": {"tcn": {"training_steps": 300}}}


@needs_demos
@pytest.mark.parametrize("name", REFERENCE_AGENTS)
def test_each_agent_trains_within_a_tiny_budget(name):
    agent = resolve_agent(name)
    context = context_for(ENV_ID, budget=10_000, expert_actions=getattr(agent, "uses_expert_actions", False))
    with overridden(TINY_BUDGET_OPTIONS.get(name, {})):
        policy = agent.train(context)
    if name == "bco-alpha":
        assert len(context.progress) > 1, "it ran post-demonstration rounds"
    assert 0 < context.steps_used <= 10_000
    action = policy(np.zeros(OBS_DIM, np.float32))
    assert action.shape == (1,) and np.isfinite(action).all()
    assert context.progress and all(p["env_steps"] <= 10_000 for p in context.progress)


@needs_demos
def test_a_run_with_a_given_seed_is_reproducible():
    def actions(seed):
        policy = resolve_agent("gaifo").train(context_for(ENV_ID, budget=10_000, seed=seed))
        obs = load_demos(ENV_ID, n_demos=1)[0].observations[:50]
        return np.stack([policy(o) for o in obs])

    assert np.array_equal(actions(3), actions(3))
    assert not np.array_equal(actions(3), actions(4))


def permutation_p_value(trained: np.ndarray, untrained: np.ndarray, rounds: int = 20_000) -> float:
    """One-sided p-value that ``trained`` has the higher mean, by random label permutations."""
    rng = np.random.default_rng(0)
    pooled, n = np.concatenate([trained, untrained]), len(trained)
    observed = trained.mean() - untrained.mean()
    diffs = [(p[:n].mean() - p[n:].mean()) for p in (rng.permutation(pooled) for _ in range(rounds))]
    return (1 + np.sum(np.array(diffs) >= observed)) / (rounds + 1)


# (agent, pendulum task, budget): the short budgets a slow test affords
LEARNING = [
    ("gaifo", "IfO/InvertedDoublePendulum-v0", 150_000),
    ("gail", "IfO/InvertedDoublePendulum-v0", 150_000),
    ("bco", "IfO/InvertedDoublePendulum-v0", 50_000),
    ("bco-alpha", "IfO/InvertedDoublePendulum-v0", 100_000),
    ("tcn", "IfO/InvertedPendulumSwingup-v0", 150_000),  # TCN fails on the double pendulum, as in the paper
    # off-policy: one SAC update per env step after 10k uniform ones; on tuning seed 100 its training return reached
    # the expert's 9,359 at 30k (python scripts/learning_check.py dacfo --task InvertedDoublePendulum --seed 100
    # --steps 60000: 287 at 10k, 1,443 at 20k, 5,740 at 25k)
    ("dacfo", "IfO/InvertedDoublePendulum-v0", 40_000),
    # the shared core on the true reward: the optimizer itself learns
    ("ifo_bench_agents.reinforcement:EnvRewardRL", "IfO/InvertedDoublePendulum-v0", 100_000),
]


def untrained_policy(name: str, env_id: str) -> DeterministicPolicy:
    """The agent's policy network as initialized, before any training."""
    config = task_config(task_of(env_id))
    with ifo_bench.make(env_id) as env:
        obs_dim, act_dim = env.observation_space.shape[0], env.action_space.shape[0]
    torch.manual_seed(0)
    if name.startswith("bco"):
        cfg = section(config, "bco", BCOConfig)
        network = Regressor(obs_dim, act_dim, cfg.hidden, cfg.activation)
        network.set_input_statistics(np.concatenate([d.observations for d in load_demos(env_id, n_demos=10)]))
        return DeterministicPolicy(ClippedOutput(network))
    if name == "dacfo":  # its actor as train_dacfo makes it, through the absorbing-state flag
        cfg = section(config, "sac", SACConfig)
        actor = SoftActorCritic(obs_dim + int(cfg.absorbing_states), act_dim, cfg).actor
        return DeterministicPolicy(PolicyMean(EnvActor(actor, cfg.absorbing_states)))
    return PolicyOptimizer(obs_dim, act_dim, section(config, "rl", RLConfig)).deterministic_policy()


@pytest.mark.parametrize("name", ["gaifo", "tcn"])
def test_the_core_refuses_a_budget_below_one_iteration_with_the_numbers(name):
    steps = rl_config().steps_per_iteration
    with pytest.raises(ValueError, match=f"at least one iteration of {steps:,} env steps.*only {steps - 1:,}"):
        resolve_agent(name).train(context_for(ENV_ID, budget=steps - 1))


@pytest.mark.parametrize("name", ["gaifo", "gail"])
def test_the_core_refuses_a_small_budget_before_it_builds_an_env(name, monkeypatch):
    context = context_for(ENV_ID, budget=10, expert_actions=name == "gail")
    built = []
    make_env = context.make_env
    monkeypatch.setattr(context, "make_env", lambda **kwargs: built.append(kwargs) or make_env(**kwargs))
    with pytest.raises(ValueError, match="at least one iteration"):
        resolve_agent(name).train(context)
    assert built == []


def test_bco_refuses_a_budget_too_small_to_explore():
    with pytest.raises(ValueError, match="BCO needs env steps to explore"):
        resolve_agent("bco").train(context_for(ENV_ID, budget=10))


@pytest.mark.slow
@pytest.mark.parametrize("name,env_id,budget", LEARNING)
def test_each_agent_learns_on_a_short_budget(name, env_id, budget):
    agent = resolve_agent(name)
    uses_actions = getattr(agent, "uses_expert_actions", False)
    policy = agent.train(context_for(env_id, budget=budget, n_demos=10, expert_actions=uses_actions))
    untrained = untrained_policy(name, env_id)
    seeds = list(range(555_000, 555_010))
    trained_returns = np.array(policy_returns(env_id, policy, seeds))
    untrained_returns = np.array(policy_returns(env_id, untrained, seeds))
    p = permutation_p_value(trained_returns, untrained_returns)
    assert p < 0.01, (trained_returns.mean(), untrained_returns.mean(), p)


@needs_demos
def test_the_env_reward_diagnostic_learns_from_the_env_reward_and_is_no_plug_in():
    from ifo_bench.agent import registered_agents
    from ifo_bench_agents.reinforcement import EnvReward

    batch, _ = _batch()
    assert np.array_equal(EnvReward().rewards(batch), batch.env_rewards)
    agent = resolve_agent("ifo_bench_agents.reinforcement:EnvRewardRL")
    assert agent.name not in registered_agents()  # it reads the task reward: not an IfO agent
    context = context_for(ENV_ID, budget=10_000)
    policy = agent.train(context)
    assert 0 < context.steps_used <= 10_000
    assert policy(np.zeros(OBS_DIM, np.float32)).shape == (1,)
    assert "train_return" in context.progress[-1]


@pytest.mark.parametrize("change, message", [
    ({"budget": -5}, "budget must be a positive number of env steps"),
    ({"budget": 0}, "budget must be a positive number of env steps"),
    ({"seed": 1.5}, "seed must be an integer"),
    ({"env_id": "IfO/Nope-v0"}, "unknown task"),
])
def test_a_context_made_by_hand_refuses_what_contradicts_itself(change, message):
    """TrainContext accepted budget=-5."""
    import logging

    fields = dict(env_id=ENV_ID, demos=[], seed=0, budget=100, logger=logging.getLogger("test"))
    with pytest.raises(ValueError, match=message):
        TrainContext(**{**fields, **change})


def test_a_context_derives_task_and_obs_type_and_keeps_its_state_out_of_the_constructor():
    """task and obs_type could contradict env_id, and six private fields were constructor arguments."""
    import inspect

    context = TrainContext(env_id="IfO/Hopper-pixels-v0", demos=[], seed=0, budget=10)
    assert (context.task, context.obs_type, context.steps_left, context.resumes) == ("Hopper", "pixels", 10, 0)
    assert context.observation_space.shape == (4, 64, 64)
    parameters = inspect.signature(TrainContext).parameters
    assert list(parameters) == ["env_id", "demos", "seed", "budget", "logger", "env_reward", "expert_actions",
                                "snapshots", "on_progress"]
    for derived in ("task", "obs_type", "_link"):
        with pytest.raises(TypeError, match=derived):
            TrainContext(env_id=ENV_ID, demos=[], seed=0, budget=10, **{derived: "Hopper"})
    assert "_link" not in repr(context) and "env_id='IfO/Hopper-pixels-v0'" in repr(context)


@pytest.mark.parametrize("settings, budget", [
    ({"pre_demo_steps": 2000, "alpha": 0.5}, 2500),  # exploring takes 2,000 and a round 1,000: none fits
    ({"pre_demo_steps": 2000, "alpha": 0.0}, 10_000),  # a round of no steps
])
def test_bco_alpha_refuses_a_budget_without_room_for_a_post_demonstration_round(settings, budget):
    """bco-alpha returned plain BCO, under its own name, when no round fit the budget."""
    context = context_for("IfO/InvertedDoublePendulum-v0", budget)
    with overridden({"bco": settings}), pytest.raises(ValueError, match="needs room for a post-demonstration round"
                                                      ) as info:
        resolve_agent("bco-alpha").train(context)
    assert f"{budget:,}-step budget" in str(info.value) and context.steps_used == 0, "refused before exploring"
