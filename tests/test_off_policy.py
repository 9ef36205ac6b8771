"""DACfO, the off-policy agent: its absorbing states, replay buffer, SAC's parts, its
discriminator, and short runs (shapes, budget, reproducibility, clear refusals)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from ifo_bench.agent import resolve_agent
from ifo_bench.demos import load_demos
from ifo_bench_agents import off_policy
from ifo_bench_agents.adversarial import DiscriminatorConfig, discriminator_loss
from ifo_bench_agents.config import overridden
from ifo_bench_agents.networks import mlp
from ifo_bench_agents.off_policy import (
    Actor,
    CriticPair,
    InverseActionConfig,
    InverseActionModel,
    InverseActionRegularizer,
    ReplayBuffer,
    SACConfig,
    SoftActorCritic,
    TransitionDiscriminator,
    expert_state_pairs,
    expert_transitions,
    replay_transitions,
    with_flag,
)
from ifo_bench_agents.sampling import Batch
from test_agents import ENV_ID, OBS_DIM, context_for, needs_demos

AGENT = "ifo_bench_agents.off_policy:DACfO"
#: DACfO shrunk to a test's budget: small networks, a short warm-up, a curve point every 500 steps
SHORT = {"sac": {"hidden": [32, 32], "learning_starts": 500, "record_every": 500, "batch_size": 64,
                 "gradient_steps": 2},
         "dac": {"hidden": [32, 32], "batch_size": 64}}


#: the inverse-action regularizer on, at a test's scale
IDM_ON = {"idm": {"weight": 0.1, "hidden": [32, 32], "batch_size": 64, "pretrain_updates": 20, "update_every": 200,
                  "updates": 5}}


def _idm_config(**changes) -> InverseActionConfig:
    values = dict(weight=0.1, decay=False, hidden=[32, 32], activation="tanh", learning_rate=3e-3, l2=0.0,
                  batch_size=128, pretrain_updates=10, update_every=100, updates=5)
    return InverseActionConfig(**{**values, **changes})


def _config(**changes) -> SACConfig:
    values = dict(hidden=[32, 32], activation="relu", learning_rate=1e-3, linear_lr_decay=False, buffer_size=1000,
                  batch_size=32, gamma=0.9, tau=0.05, train_freq=4, gradient_steps=4, learning_starts=100)
    return SACConfig(**{**values, **changes})


def _batch(terminated_at: int | None, steps: int = 4, obs_dim: int = 2) -> Batch:
    obs = np.arange(steps * obs_dim, dtype=np.float32).reshape(steps, 1, obs_dim) + 1
    terminated = np.zeros((steps, 1), bool)
    truncated = np.zeros((steps, 1), bool)
    if terminated_at is not None:
        terminated[terminated_at] = True
    truncated[-1] = True  # the batch's cut: not an episode end
    return Batch(obs=obs, actions=np.full((steps, 1, 1), 2.0, np.float32), next_obs=obs + 100,
                 env_rewards=np.zeros((steps, 1), np.float32), terminated=terminated, truncated=truncated,
                 timesteps=np.zeros((steps, 1), np.int64), cut=np.array([True]))


def test_a_termination_leads_to_the_absorbing_state_which_loops_on_itself():
    obs, actions, next_obs, done = replay_transitions(_batch(terminated_at=1), absorbing=True)
    absorbing = np.array([0, 0, 1], np.float32)
    assert len(obs) == 5 and not done.any()  # 4 steps + the absorbing self-loop; every target bootstraps
    assert np.array_equal(next_obs[1], absorbing) and np.array_equal(obs[2], absorbing)
    assert np.array_equal(next_obs[2], absorbing) and np.array_equal(actions[2], [0.0])
    assert np.array_equal(obs[0], [1, 2, 0]) and np.array_equal(next_obs[0], [101, 102, 0])
    assert np.array_equal(obs[3], [5, 6, 0]) and actions.max() == 1.0  # actions clipped to the space
    # the batch's cut (truncated) is no end: the last step keeps its true next state
    assert np.array_equal(next_obs[-1], [107, 108, 0])


def test_each_termination_gets_its_own_absorbing_self_loop_in_order():
    batch = _batch(terminated_at=0, steps=5)
    batch.terminated[3] = True
    obs, actions, next_obs, _ = replay_transitions(batch, absorbing=True)
    flags = obs[:, -1].tolist()
    assert flags == [0, 1, 0, 0, 0, 1, 0]  # step 0, its loop, steps 1-3, step 3's loop, step 4
    assert np.array_equal(obs[2], [3, 4, 0]) and np.array_equal(obs[4], [7, 8, 0])
    assert next_obs[0, -1] == 1 and next_obs[4, -1] == 1 and next_obs[2, -1] == 0
    assert actions[[1, 5]].tolist() == [[0.0], [0.0]]


def test_without_absorbing_states_a_termination_stops_the_bootstrap():
    obs, _, next_obs, done = replay_transitions(_batch(terminated_at=1), absorbing=False)
    assert obs.shape == (4, 2) and done.tolist() == [0, 1, 0, 0]
    assert np.array_equal(next_obs[1], [103, 104])


def test_the_replay_buffer_wraps_around_and_round_trips():
    buffer = ReplayBuffer(capacity=5, obs_dim=2, act_dim=1)
    rows = np.arange(7, dtype=np.float32)
    buffer.add(np.stack([rows, rows], 1), rows[:, None], np.stack([rows, rows], 1) + 1, np.zeros(7))
    assert buffer.size == 5 and sorted(buffer.obs[:, 0]) == [2, 3, 4, 5, 6]
    copy = ReplayBuffer(capacity=5, obs_dim=2, act_dim=1)
    copy.load_state_dict(buffer.state_dict())
    a, b = (x.sample(16, torch.Generator().manual_seed(1)) for x in (buffer, copy))
    assert all(torch.equal(a[k], b[k]) for k in a) and copy.next == buffer.next


def test_the_critic_pair_is_two_mlps_evaluated_at_once():
    torch.manual_seed(0)
    pair = CriticPair(5, [16, 8], "relu")
    torch.manual_seed(0)
    nets = [mlp(5, 1, [16, 8], "relu") for _ in range(2)]  # the same draws: each member starts as its mlp
    inputs = torch.randn(30, 5)
    q = pair(inputs)
    assert q.shape == (2, 30)
    for member, net in enumerate(nets):
        assert torch.allclose(q[member], net(inputs).squeeze(-1), atol=1e-6)
    # detached: the actor's loss reaches the inputs (the actions), never the critics' parameters
    inputs.requires_grad_(True)
    pair(inputs, detached=True).sum().backward()
    assert inputs.grad is not None and inputs.grad.abs().sum() > 0
    assert all(p.grad is None for p in pair.parameters())


def test_the_actors_log_probability_is_the_squashed_gaussians():
    torch.manual_seed(0)
    actor = Actor(3, 2, [16], "relu")
    obs, noise = torch.randn(50, 3), torch.randn(50, 2)
    actions, log_prob = actor.sample_with_log_prob(obs, noise)
    mean, log_std = (x.detach().double() for x in actor._mean_log_std(obs))
    pre_tanh = mean + log_std.exp() * noise.double()  # in float64, where 1 - tanh^2 keeps its digits
    direct = torch.distributions.Normal(mean, log_std.exp()).log_prob(pre_tanh).sum(-1) - \
        torch.log(1 - torch.tanh(pre_tanh) ** 2).sum(-1)
    assert torch.allclose(log_prob.detach().double(), direct, atol=1e-4) and actions.abs().max() < 1


def test_sac_learns_the_soft_value_of_a_constant_reward():
    """Reward 1 forever, gamma 0.5: the soft Q is (1 + gamma * alpha * entropy) / (1 - gamma)
    (the entropy bonus comes with the next state)."""
    torch.manual_seed(0)
    agent = SoftActorCritic(3, 1, _config(gamma=0.5, tau=0.1))
    buffer = ReplayBuffer(200, 3, 1)
    states = np.random.default_rng(0).normal(size=(200, 3)).astype(np.float32)
    buffer.add(states, np.zeros((200, 1), np.float32), states, np.zeros(200))
    generator = torch.Generator().manual_seed(0)
    for _ in range(400):
        logs = agent.update(buffer.sample(32, generator), torch.ones(32), generator)
    soft_value = (1 + 0.5 * logs["alpha"] * logs["entropy"]) / (1 - 0.5)
    assert logs["q"] == pytest.approx(soft_value, rel=0.1) and logs["critic_loss"] < 1.0


def test_the_discriminator_tells_the_demos_from_other_transitions_and_rewards_expert_like_ones():
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    expert = rng.normal(1.0, 0.1, size=(500, 4)).astype(np.float32)
    config = DiscriminatorConfig(hidden=[32, 32], activation="tanh", learning_rate=1e-3, updates_per_iteration=200,
                                 batch_size=64, gradient_penalty=10.0)
    discriminator = TransitionDiscriminator(expert, config, seed=0)
    replay = ReplayBuffer(500, 2, 1)
    imitator = rng.normal(-1.0, 0.1, size=(500, 4)).astype(np.float32)
    replay.add(imitator[:, :2], np.zeros((500, 1), np.float32), imitator[:, 2:], np.zeros(500))
    first = discriminator.update(replay)
    assert first["d_imitator"] > first["d_expert"]
    samples = [{"obs": torch.as_tensor(x[:50, :2]), "next_obs": torch.as_tensor(x[:50, 2:])}
               for x in (expert, imitator)]
    rewards = [float(discriminator.rewards(sample).mean()) for sample in samples]
    assert rewards[0] > 0 > rewards[1]  # -logit D: expert-like transitions earn, the imitator's cost


@needs_demos
def test_the_demos_transitions_are_flagged_as_never_absorbing():
    context = context_for(ENV_ID, budget=1000, n_demos=2)
    pairs = expert_transitions(context, absorbing=True)
    demos = load_demos(ENV_ID, n_demos=2)
    assert pairs.shape == (sum(len(d.observations) - 1 for d in demos), 2 * (OBS_DIM + 1))
    assert not pairs[:, OBS_DIM].any() and not pairs[:, -1].any()
    assert np.array_equal(pairs[0, :OBS_DIM], demos[0].observations[0].astype(np.float32))


@needs_demos
def test_a_short_run_spends_its_budget_records_its_curve_and_is_reproducible():
    def run(seed):
        context = context_for(ENV_ID, budget=1504, seed=seed)
        with overridden(SHORT):
            policy = resolve_agent(AGENT).train(context)
        return context, policy

    context, policy = run(3)
    # 8 steps a round; the first update after the warm-up's 500 steps, a curve point every 500 after it
    assert context.steps_used == 1504 and [p["env_steps"] for p in context.progress] == [504, 1008]
    assert {"d_loss", "critic_loss", "alpha", "learned_reward"} <= set(context.progress[-1])
    obs = load_demos(ENV_ID, n_demos=1)[0].observations[:20]
    actions = np.stack([policy(o) for o in obs])
    assert actions.shape == (20, 1) and np.abs(actions).max() <= 1.0
    again, other_seed = run(3)[1], run(4)[1]  # one run each (inside the comprehensions: one per observation)
    assert np.array_equal(actions, np.stack([again(o) for o in obs]))
    assert not np.array_equal(actions, np.stack([other_seed(o) for o in obs]))


@needs_demos
def test_d_trains_every_update_every_rounds_and_sac_every_round(monkeypatch):
    calls = {"d": 0, "sac": 0}
    d_update, sac_update = TransitionDiscriminator.update, SoftActorCritic.update

    def count(name, method):
        def counted(self, *args):
            calls[name] += 1
            return method(self, *args)
        return counted

    monkeypatch.setattr(TransitionDiscriminator, "update", count("d", d_update))
    monkeypatch.setattr(SoftActorCritic, "update", count("sac", sac_update))
    context = context_for(ENV_ID, budget=1504, seed=0)
    with overridden({**SHORT, "dac": {**SHORT["dac"], "update_every": 50}}):
        resolve_agent(AGENT).train(context)
    rounds = (1504 - 504) // 8 + 1  # 8 steps a round; learning from the round that reaches 500 steps
    assert calls == {"d": len(range(0, rounds, 50)), "sac": 2 * rounds}
    assert all("d_loss" in point for point in context.progress)  # D's last logs at every curve point


@needs_demos
def test_a_budget_without_room_to_learn_is_refused_with_the_numbers():
    with overridden(SHORT), pytest.raises(ValueError, match=r"needs at least 508 env steps .* only 400"):
        resolve_agent(AGENT).train(context_for(ENV_ID, budget=400))


def test_the_flag_column_is_appended_to_arrays_and_tensors():
    assert with_flag(np.zeros((2, 3), np.float32), 1.0)[:, -1].tolist() == [1.0, 1.0]
    assert with_flag(torch.zeros(3), 0.0).shape == (4,)


@needs_demos
def test_d_sees_the_imitators_transitions_as_it_sees_the_demos(monkeypatch):
    """The method's definition: D(s, s') on flagged state pairs, the replay's built exactly
    as the demos' (a demo replayed as the imitator's batch gives D the same rows)."""
    demo = load_demos(ENV_ID, n_demos=1)[0]
    obs = demo.observations.astype(np.float32)
    steps = len(obs) - 1
    batch = Batch(obs=obs[:-1, None], actions=np.zeros((steps, 1, 1), np.float32), next_obs=obs[1:, None],
                  env_rewards=np.zeros((steps, 1), np.float32), terminated=np.zeros((steps, 1), bool),
                  truncated=np.zeros((steps, 1), bool), timesteps=np.zeros((steps, 1), np.int64))
    replay = ReplayBuffer(steps, OBS_DIM + 1, 1)
    replay.add(*replay_transitions(batch, absorbing=True))
    as_imitator = np.hstack([replay.obs, replay.next_obs])
    as_expert = expert_transitions(context_for(ENV_ID, budget=1000, n_demos=1), absorbing=True)
    assert np.array_equal(as_imitator, as_expert)
    # ... and D trains and rewards on exactly those rows
    fed = []

    def spy(model, expert, imitator, config):
        fed.append(imitator)
        return discriminator_loss(model, expert, imitator, config)

    monkeypatch.setattr(off_policy, "discriminator_loss", spy)
    config = DiscriminatorConfig(hidden=[8], activation="tanh", learning_rate=1e-3, updates_per_iteration=2,
                                 batch_size=16)
    discriminator = TransitionDiscriminator(as_expert, config, seed=0)
    discriminator.update(replay)
    rows = {tuple(row) for row in as_imitator}
    assert len(fed) == 2 and all(tuple(row) in rows for batch_ in fed for row in batch_.numpy())
    sample = replay.sample(16, torch.Generator().manual_seed(0))
    expected = -discriminator.model.logits(torch.cat([sample["obs"], sample["next_obs"]], dim=-1)).detach()
    assert torch.equal(discriminator.rewards(sample), expected)


def _transitions(n: int, absorbing: bool, seed: int = 0) -> ReplayBuffer:
    """A replay of ``s' = s + 0.5 * (a, 0)`` on 3-dim states, 2-dim actions in [-1, 1]: I's
    answer is ``a = 2 * (s' - s)[:2]``."""
    rng = np.random.default_rng(seed)
    states = rng.normal(size=(n, 3)).astype(np.float32)
    actions = rng.uniform(-1, 1, size=(n, 2)).astype(np.float32)
    next_states = states + 0.5 * np.hstack([actions, np.zeros((n, 1), np.float32)])
    if absorbing:
        states, next_states = with_flag(states, 0.0), with_flag(next_states, 0.0)
    replay = ReplayBuffer(n, states.shape[1], 2)
    replay.add(states, actions, next_states, np.zeros(n, np.float32))
    return replay


def test_the_inverse_model_learns_what_action_made_a_transition():
    replay = _transitions(2000, absorbing=True)
    model = InverseActionModel(3, 2, _idm_config(), absorbing=True, seed=0)
    first = model.update(replay, 1)["inverse_loss"]
    last = model.update(replay, 600)["inverse_loss"]
    assert last < 0.1 * first and last < 0.02  # the actions' own variance is 1/3
    states, next_states = torch.tensor([[0.2, -0.1, 0.3]]), torch.tensor([[0.5, -0.3, 0.3]])  # a = (0.6, -0.4)
    assert torch.allclose(model.infer(states, next_states), torch.tensor([[0.6, -0.4]]), atol=0.1)
    assert model.infer(states, states + torch.tensor([[5.0, 5.0, 0.0]])).max() <= 1.0  # clipped to the bounds


def test_the_inverse_model_never_trains_on_the_absorbing_states_transitions():
    """The absorbing state's self-loop (action 0) and a step into it tell nothing of an action."""
    replay = _transitions(50, absorbing=True)
    replay.obs[:, -1] = 1.0  # every row starts at the absorbing state ...
    model = InverseActionModel(3, 2, _idm_config(), absorbing=True, seed=0)
    before = [p.detach().clone() for p in model.net.parameters()]
    assert np.isnan(model.update(replay, 5)["inverse_loss"])
    replay.obs[:, -1], replay.next_obs[:, -1] = 0.0, 1.0  # ... or steps into it
    model.update(replay, 5)
    assert all(torch.equal(a, b) for a, b in zip(before, model.net.parameters(), strict=True))
    assert float(model.norm.count) < 1  # nothing reached the running statistics either


def test_the_regularizer_pulls_the_actors_mean_action_toward_the_inferred_actions():
    model = InverseActionModel(3, 1, _idm_config(), absorbing=True, seed=0)
    with torch.no_grad():  # I infers 0.5 for every transition
        for parameter in model.net.parameters():
            parameter.zero_()
        model.net[-1].bias.fill_(0.5)
    states = np.random.default_rng(1).normal(size=(40, 3)).astype(np.float32)
    regularizer = InverseActionRegularizer(model, states, states + 0.1)
    actor = Actor(4, 1, [16], "relu")  # on flagged states
    flagged = with_flag(torch.as_tensor(states), 0.0)
    penalty = regularizer.penalty(2.0, 40)
    assert torch.isclose(penalty(actor), 2.0 * (actor.mean_action(flagged) - 0.5).pow(2).mean(), rtol=0.2)
    optimizer = torch.optim.Adam(actor.parameters(), lr=1e-2)
    for _ in range(300):
        loss = regularizer.penalty(2.0, 40)(actor)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    assert torch.allclose(actor.mean_action(flagged), torch.full((40, 1), 0.5), atol=0.05)


def test_a_negative_regularizer_weight_is_refused():
    with pytest.raises(ValueError, match=r"\[idm\] weight must be >= 0"):
        _idm_config(weight=-0.1)


@needs_demos
def test_i_sees_the_demos_transitions_as_it_sees_the_imitators():
    """The regularizer's definition: I infers on the demos' unflagged (s, s') as it fits the
    replay's, and the actor is penalized on the flagged demo states it acts on."""
    context = context_for(ENV_ID, budget=1000, n_demos=1)
    states, next_states = expert_state_pairs(context)
    flagged = expert_transitions(context, absorbing=True)
    assert np.array_equal(with_flag(states, 0.0), flagged[:, : OBS_DIM + 1])
    assert np.array_equal(with_flag(next_states, 0.0), flagged[:, OBS_DIM + 1:])
    demo = context.demos[0].observations.astype(np.float32)
    assert np.array_equal(states, demo[:-1]) and np.array_equal(next_states, demo[1:])


@needs_demos
def test_a_short_run_with_the_inverse_action_regularizer_trains_i_and_penalizes_the_actor(monkeypatch):
    fits = []
    update = InverseActionModel.update

    def counted(self, replay, steps):
        fits.append(steps)
        return update(self, replay, steps)

    monkeypatch.setattr(InverseActionModel, "update", counted)
    context = context_for(ENV_ID, budget=1504, seed=0)
    with overridden({**SHORT, **IDM_ON}):
        resolve_agent(AGENT).train(context)
    # the long first fit when learning starts (504 steps), then 5 steps every 200 env steps
    assert fits[0] == 20 and set(fits[1:]) == {5} and len(fits) == 1 + (1504 - 504) // 200
    assert all({"inverse_loss", "actor_penalty"} <= set(point) for point in context.progress)
    assert all(point["actor_penalty"] > 0 for point in context.progress)


@needs_demos
def test_the_regularizer_pulls_the_actor_at_each_demo_state_toward_i_on_that_transition(monkeypatch):
    """The regularizer's definition: I infers on demo pairs (s_t, s_t+1) of one demo, and the
    actor's mean action is compared to that inference at the same s_t (flagged, as it acts)."""
    context = context_for(ENV_ID, budget=1000, n_demos=2)
    states, next_states = expert_state_pairs(context)
    demo_pairs = {tuple(np.hstack([s, n])) for s, n in zip(states, next_states, strict=True)}
    model = InverseActionModel(OBS_DIM, 1, _idm_config(), absorbing=True, seed=0)
    fed_i = []

    def spy_infer(self, s, n):
        fed_i.append((s, n))
        return s[:, :1]  # an "inference" that names its own input: the state's first coordinate

    monkeypatch.setattr(InverseActionModel, "infer", spy_infer)
    regularizer = InverseActionRegularizer(model, states, next_states)
    actor = Actor(OBS_DIM + 1, 1, [16], "relu")
    fed_actor = []
    mean_action = actor.mean_action
    monkeypatch.setattr(actor, "mean_action", lambda obs: fed_actor.append(obs) or mean_action(obs))
    penalty = regularizer.penalty(1.0, 32)(actor)
    (s, n), (acted_on,) = fed_i[0], fed_actor
    assert all(tuple(row) in demo_pairs for row in torch.cat([s, n], dim=1).numpy())  # true (s_t, s_t+1) pairs
    assert torch.equal(acted_on, with_flag(s, 0.0))  # the actor at the same s_t, flagged as not absorbing
    assert torch.isclose(penalty, (mean_action(acted_on) - s[:, :1]).pow(2).mean())
