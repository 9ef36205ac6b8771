"""Each reference method's definition: what every learned part is fed, checked against the
data itself during a short training run (not only that the plumbing runs).

- GAIfO's D sees state transitions (s_t, s_t+1) only: the demos' and the imitator's own env
  transitions, built the same way, and every imitator transition is scored by D;
- GAIL's D sees state-action pairs (s_t, a_t): the demos' with the expert's actions, the
  imitator's with the actions it took (clipped to the action bounds);
- BCO's inverse model M(s_t, s_t+1) -> a_t is fitted on the agent's own transitions and the
  actions it took, and infers the demos' actions from their transitions; the policy is cloned
  on the demos' s_t and those inferred actions;
- TCN's embedding is fitted on demo frames only, and the reward of reaching s_t+1 at time
  t+1 is exp(-|phi(s_t+1) - mean over demos of phi(demo_t+1)| / scale).

A recorder between the agent and its envs sees every transition; spies on the learned parts
see every input. A change to what any of them is fed fails here (scripts/mutation_check.py
plants such changes).
"""

from __future__ import annotations

import logging

import gymnasium as gym
import numpy as np
import pytest
import torch

from ifo_bench.agent import TrainContext, resolve_agent
from ifo_bench.demos import load_demos
from ifo_bench_agents.adversarial import Discriminator
from ifo_bench_agents.config import overridden, section, task_config
from ifo_bench_agents.supervised import Regressor
from ifo_bench_agents.tcn import Embedding, TCNConfig, TimeAlignedReward
from shipped import SHIPPED_TASKS

ENV_ID = "IfO/InvertedDoublePendulum-v0"
TASK = "InvertedDoublePendulum"
OBS_DIM = 9
SHORT = {"rl": {"steps_per_iteration": 500, "n_envs": 2, "value_epochs": 1},
         "adversarial": {"updates_per_iteration": 2, "batch_size": 64},
         "bco": {"pre_demo_steps": 1000, "inverse_epochs": 1, "policy_epochs": 1},
         "tcn": {"training_steps": 20}}
pytestmark = pytest.mark.skipif(TASK not in SHIPPED_TASKS, reason="the double-pendulum demos are not shipped")


def key(*parts: np.ndarray) -> bytes:
    """One row of float32 values, as bytes (rows are compared exactly)."""
    return np.concatenate([np.asarray(p, np.float32).ravel() for p in parts]).tobytes()


def rows(array: np.ndarray) -> list[bytes]:
    return [key(r) for r in np.asarray(array, np.float32)]


class Recorder(gym.Wrapper):
    """Every transition of the env: (s, a as sent, s', steps since the reset before s')."""

    def __init__(self, env: gym.Env, log: list):
        super().__init__(env)
        self.log, self.obs, self.t = log, None, 0

    def reset(self, **kwargs):
        self.obs, info = self.env.reset(**kwargs)
        self.t = 0
        return self.obs, info

    def step(self, action):
        next_obs, reward, terminated, truncated, info = self.env.step(action)
        self.t += 1
        self.log.append((np.array(self.obs), np.array(action, np.float32), np.array(next_obs), self.t))
        self.obs = next_obs
        return next_obs, reward, terminated, truncated, info


def recorded_run(agent_name: str, monkeypatch, budget: int, spies: dict) -> tuple[TrainContext, list]:
    """Train ``agent_name`` on the double pendulum with short settings, the envs recorded and
    ``spies`` (``(owner, attribute) -> list``) recording what each spied method is called with."""
    agent = resolve_agent(agent_name)
    context = TrainContext(env_id=ENV_ID, demos=load_demos(ENV_ID, n_demos=3), seed=0, budget=budget,
                           logger=logging.getLogger("test"),
                           expert_actions=getattr(agent, "uses_expert_actions", False))
    transitions: list = []
    make_env = context.make_env
    monkeypatch.setattr(context, "make_env", lambda **kw: Recorder(make_env(**kw), transitions))
    for (owner, attribute), calls in spies.items():
        original = getattr(owner, attribute)

        def spy(self, *args, _original=original, _calls=calls):
            out = _original(self, *args)
            _calls.append((self, [a.detach().numpy().copy() if torch.is_tensor(a) else a for a in args], out))
            return out

        monkeypatch.setattr(owner, attribute, spy)
    with overridden(SHORT):
        agent.train(context)
    assert transitions, "the agent stepped its envs"
    return context, transitions


def demo_transitions(context: TrainContext) -> set[bytes]:
    return {key(d.observations[t], d.observations[t + 1]) for d in context.demos
            for t in range(len(d.observations) - 1)}


@pytest.mark.parametrize("name", ["gaifo", "gaifo-ppo"])
def test_gaifos_discriminator_sees_state_transitions_of_the_demos_and_of_the_imitator_alike(name, monkeypatch):
    seen: list = []
    context, transitions = recorded_run(name, monkeypatch, 1000, {(Discriminator, "logits"): seen})
    inputs = np.concatenate([args[0] for _, args, _ in seen])
    assert inputs.shape[1] == 2 * OBS_DIM, "D sees (s, s'): no action, no more"
    expert = demo_transitions(context)
    imitator = {key(s, s_next) for s, _, s_next, _ in transitions}
    fed = set(rows(inputs))
    assert fed <= expert | imitator, "every D input is a demo transition or one of the imitator's own"
    assert fed & expert and imitator <= fed, "D trains on the demos' and scores every imitator transition"


def test_gails_discriminator_sees_state_action_pairs(monkeypatch):
    seen: list = []
    context, transitions = recorded_run("gail", monkeypatch, 1000, {(Discriminator, "logits"): seen})
    inputs = np.concatenate([args[0] for _, args, _ in seen])
    assert inputs.shape[1] == OBS_DIM + 1
    expert = {key(d.observations[t], np.clip(d.actions[t], -1, 1)) for d in context.demos_with_actions()
              for t in range(len(d.actions))}
    imitator = {key(s, np.clip(a, -1, 1)) for s, a, _, _ in transitions}
    fed = set(rows(inputs))
    assert fed <= expert | imitator and fed & expert and imitator <= fed


def test_bcos_inverse_model_learns_from_its_own_transitions_and_labels_the_demos(monkeypatch):
    fits: list = []
    predictions: list = []
    context, transitions = recorded_run("bco", monkeypatch, 1000, {(Regressor, "fit"): fits,
                                                                    (Regressor, "predict"): predictions})
    taken = {key(s, s_next): a for s, a, s_next, _ in transitions}
    (inverse_fit,) = [args for _, args, _ in fits if args[0].shape[1] == 2 * OBS_DIM]
    x, y = inverse_fit[0], inverse_fit[1]
    assert len(x) == len(transitions)
    for row, action in zip(rows(x), np.asarray(y, np.float32), strict=True):
        assert row in taken, "M is fitted on the agent's own (s, s')"
        assert np.array_equal(taken[row], action), "... with the action it took there"
    (inferred_call,) = [(args, out) for _, args, out in predictions if args[0].shape[1] == 2 * OBS_DIM]
    demo_x = np.concatenate([np.hstack([d.observations[:-1], d.observations[1:]]) for d in context.demos])
    assert np.array_equal(np.asarray(inferred_call[0][0], np.float32), demo_x.astype(np.float32)), \
        "M labels the demos' (s_t, s_t+1), in order"
    (policy_fit,) = [args for _, args, _ in fits if args[0].shape[1] == OBS_DIM]
    assert np.array_equal(np.asarray(policy_fit[0], np.float32), demo_x[:, :OBS_DIM].astype(np.float32)), \
        "the policy is cloned on the demos' s_t"
    assert np.array_equal(policy_fit[1], np.clip(inferred_call[1], -1.0, 1.0)), "... with M's inferred actions"


def test_tcns_embedding_is_fitted_on_demo_frames_and_its_reward_is_the_time_aligned_distance(monkeypatch):
    embedded: list = []
    scored: list = []
    context, transitions = recorded_run("tcn", monkeypatch, 1000, {(Embedding, "forward"): embedded,
                                                                    (TimeAlignedReward, "rewards"): scored})
    demo_frames = {key(o) for d in context.demos for o in d.observations}
    reached = {key(s_next) for _, _, s_next, _ in transitions}
    # the fit and the time-step targets embed demo frames only; the rewards, the states the imitator reached
    reward_inputs = set()
    for _, (batch,), _ in scored:
        reward_inputs |= set(rows(batch.flat("next_obs")))
    for _, args, _ in embedded:
        fed = set(rows(args[0]))
        assert fed <= demo_frames or fed <= reached, "phi embeds demo frames (fit, targets) or reached states"
    assert reward_inputs == reached, "every state the imitator reached is rewarded"
    cfg = section(task_config(TASK), "tcn", TCNConfig, **SHORT["tcn"])
    steps_since_reset = {key(s_next): t for _, _, s_next, t in transitions}
    horizon = max(len(d.observations) for d in context.demos)
    for reward_model, (batch,), out in scored:
        phi = reward_model.embedding
        with torch.no_grad():
            for s_next, reward in zip(batch.flat("next_obs"), np.asarray(out).ravel(), strict=True):
                t = min(steps_since_reset[key(s_next)], horizon - 1)
                frames = np.stack([d.observations[min(t, len(d.observations) - 1)] for d in context.demos])
                target = phi(torch.as_tensor(frames)).mean(0)
                distance = torch.linalg.vector_norm(phi(torch.as_tensor(s_next[None])) - target)
                assert reward == pytest.approx(float(torch.exp(-distance / cfg.distance_scale)), rel=1e-5, abs=1e-6)
