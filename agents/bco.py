"""Behavioural Cloning from Observation (Torabi, Warnell & Stone 2018), and BCO(alpha).

1. Explore with uniform random actions for ``pre_demo_steps`` env steps (the paper's I^pre).
2. Fit an inverse-dynamics model M(s, s') -> a on that experience.
3. Infer the demonstrator's actions a_t = M(s_t, s_{t+1}) from the state-only demos.
4. Behavioural cloning: fit the policy pi(s) -> a_t.
BCO(alpha) then repeats: run pi (with Gaussian exploration noise) for
``alpha * pre_demo_steps`` further steps, add them to M's data, refit M, re-infer, refit pi,
for as many rounds as ``rounds`` and the env-step budget allow.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch

from ifo_bench_agents.config import Configured, section, task_config
from ifo_bench_agents.networks import DeterministicPolicy
from ifo_bench_agents.supervised import ClippedOutput, Regressor
from ifo_bench_agents.timing import PhaseTimer

if TYPE_CHECKING:
    from ifo_bench.agent import TrainContext
    from ifo_bench.rollout import Policy


@dataclass(frozen=True)
class BCOConfig:
    pre_demo_steps: int
    alpha: float  # BCO(alpha) only: post-demonstration steps per round, relative to pre_demo_steps
    rounds: int  # BCO(alpha) only: at most this many post-demonstration rounds
    exploration_std: float  # BCO(alpha): Gaussian noise on pi's actions while it explores
    hidden: Sequence[int]
    activation: str
    learning_rate: float
    batch_size: int
    inverse_epochs: int  # the first fit of M
    inverse_refit_epochs: int  # BCO(alpha): each later refit continues from the last fit
    policy_epochs: int  # the first fit of pi
    policy_refit_epochs: int  # BCO(alpha): each later refit continues from the last fit


class _Experience:
    def __init__(self):
        self.states, self.actions, self.next_states = [], [], []

    def arrays(self):
        return np.asarray(self.states), np.asarray(self.actions), np.asarray(self.next_states)


def _explore(env, act, steps: int, seed: int, experience: _Experience, timer: PhaseTimer) -> None:
    """Step ``env`` with ``act(obs)`` for ``steps`` steps, keeping the transitions."""
    obs, _ = env.reset(seed=seed)
    for _ in range(steps):
        with timer("policy"):
            action = act(obs)
        with timer("simulation"):
            next_obs, _, terminated, truncated, _ = env.step(action)
        experience.states.append(obs)
        experience.actions.append(action)
        experience.next_states.append(next_obs)
        if terminated or truncated:
            with timer("simulation"):
                next_obs, _ = env.reset()
        obs = next_obs


def transition_inputs(states: np.ndarray, next_states: np.ndarray) -> np.ndarray:
    """The inverse model's input ``(s, s')``, for fitting and inference alike; of frame
    stacks, the 5 frames t-3 .. t+1 (``s`` and the newest frame of ``s'``)."""
    if states.ndim == 4:
        return np.concatenate([states, next_states[:, -1:]], axis=1)
    return np.hstack([states, next_states])


def infer_actions(inverse: Regressor, states: np.ndarray, next_states: np.ndarray) -> np.ndarray:
    """The demonstrator's actions as ``M(s_t, s_{t+1})`` infers them, clipped to the action bounds."""
    return np.clip(inverse.predict(transition_inputs(states, next_states)), -1.0, 1.0)


class BCO(Configured):
    """BCO(0): one exploration phase, then behavioural cloning on inferred actions."""

    name = "bco"
    version = "1.0"
    sections = ("bco",)
    post_demo = False

    def train(self, context: TrainContext) -> Policy:
        torch.set_num_threads(1)
        torch.manual_seed(context.seed)  # network initialization: the run is a function of its seed
        cfg = section(task_config(context.task, context.obs_type), "bco", BCOConfig)
        timer, rng = PhaseTimer(), np.random.default_rng(context.seed)
        generator = torch.Generator().manual_seed(context.seed)
        env = context.make_env()
        obs_shape, act_dim = context.observation_space.shape, context.action_space.shape[0]
        demo_s = np.concatenate([d.observations[:-1] for d in context.demos])
        demo_next = np.concatenate([d.observations[1:] for d in context.demos])

        if context.steps_left < 1000:
            raise ValueError(f"BCO needs env steps to explore; only {context.steps_left} of the budget are left")
        pre_demo, round_steps = min(cfg.pre_demo_steps, context.budget), int(cfg.alpha * cfg.pre_demo_steps)
        if self.post_demo and (round_steps <= 0 or pre_demo + round_steps > context.budget):
            # without a round it would be plain BCO under BCO(alpha)'s name
            raise ValueError(f"{self.name} needs room for a post-demonstration round: exploring takes "
                             f"{pre_demo:,} of the {context.budget:,}-step budget and a round alpha x pre_demo_steps "
                             f"= {round_steps:,}; give it a larger budget or a smaller pre_demo_steps, with an alpha "
                             "above 0 that fits a round (the task's [bco] config)")
        experience = _Experience()
        inverse = Regressor(transition_inputs(demo_s[:1], demo_next[:1]).shape[1:], act_dim, cfg.hidden, cfg.activation)
        policy = Regressor(obs_shape, act_dim, cfg.hidden, cfg.activation)
        policy.set_input_statistics(demo_s)

        def refit(round_: int) -> None:
            states, actions, next_states = experience.arrays()
            x = transition_inputs(states, next_states)
            with timer("inverse_model"):
                if round_ == 0:
                    inverse.set_input_statistics(x)
                epochs = cfg.inverse_epochs if round_ == 0 else cfg.inverse_refit_epochs
                inverse_loss = inverse.fit(x, actions, epochs, cfg.batch_size, cfg.learning_rate, generator)
                inferred = infer_actions(inverse, demo_s, demo_next)
            with timer("policy"):
                epochs = cfg.policy_epochs if round_ == 0 else cfg.policy_refit_epochs
                policy_loss = policy.fit(demo_s, inferred, epochs, cfg.batch_size, cfg.learning_rate, generator)
            context.record_progress(inverse_loss=inverse_loss, bc_loss=policy_loss, **timer.summary())
            context.logger.info("round %d: %d transitions, inverse loss %.4f, BC loss %.4f", round_,
                                len(states), inverse_loss, policy_loss)

        def snapshot(next_round: int) -> dict:
            """What a resume needs at a round's end (each round starts with a seeded reset)."""
            states, actions, next_states = experience.arrays()
            return {"next_round": next_round, "inverse": inverse.state_dict(), "policy": policy.state_dict(),
                    "experience": (states, actions, next_states),
                    "rng": rng.bit_generator.state, "generator": generator.get_state(), "timer": dict(timer.seconds)}

        resumed = context.restore_snapshot()
        if resumed is None:
            uniform = lambda obs: rng.uniform(-1, 1, act_dim).astype(np.float32)  # noqa: E731
            _explore(env, uniform, min(cfg.pre_demo_steps, context.steps_left), context.seed, experience, timer)
            refit(0)
            first_round = 1
            context.checkpoint(lambda: snapshot(1))
        else:
            inverse.load_state_dict(resumed["inverse"])
            policy.load_state_dict(resumed["policy"])
            experience.states, experience.actions, experience.next_states = (list(a) for a in resumed["experience"])
            rng.bit_generator.state = resumed["rng"]
            generator.set_state(resumed["generator"])
            timer.seconds.update(resumed["timer"])
            first_round = resumed["next_round"]
        if self.post_demo:
            acting = DeterministicPolicy(ClippedOutput(policy))
            steps = round_steps

            def noisy(obs):
                return np.clip(acting(obs) + cfg.exploration_std * rng.standard_normal(act_dim), -1, 1).astype(
                    np.float32
                )

            for round_ in range(first_round, cfg.rounds + 1):
                if steps <= 0 or context.steps_left < steps:
                    break
                _explore(env, noisy, steps, context.seed + round_, experience, timer)
                refit(round_)
                context.checkpoint(functools.partial(snapshot, round_ + 1))
        context.logger.info("%s done after %d env steps; time split %s", self.name, context.steps_used, timer.summary())
        return DeterministicPolicy(ClippedOutput(policy))


class BCOAlpha(BCO):
    """BCO(alpha): BCO, then rounds of acting with the cloned policy and refitting."""

    name = "bco-alpha"
    post_demo = True
