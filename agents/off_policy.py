"""DACfO: off-policy adversarial imitation from observation, beyond the paper.

Discriminator-Actor-Critic (Kostrikov et al. 2019) with a state-only discriminator, the
"DACfO" baseline of the OPOLO paper (Zhu et al. 2020): soft actor-critic (Haarnoja et al.
2018) learns from a replay buffer, on the reward ``-logit D(s, s')`` of a discriminator
trained on replay transitions against the demos' (D near 1 for the imitator's, as GAIfO's:
``-logit D = log D_expert - log(1 - D_expert)``, DAC's reward), with a zero-centred
gradient penalty on the expert inputs. Terminations lead to an absorbing state (DAC's fix for
the survival or early-exit bias of a learned reward): each state carries an absorbing flag,
a terminal step goes to the absorbing state, which loops on itself, and D learns what that
is worth from the demos, whose episodes do not terminate. The env's reward is never read.

OPOLO's inverse-action regularizer (Zhu et al. 2020) is an option (``[idm] weight``, 0: off):
an inverse-dynamics model I(s, s') -> a fitted on the agent's own replay transitions infers
what the demonstrator did at each demo transition, and the actor's loss gets the squared
distance of its mean action on the demo's state to that inference. The demos' actions are
never read (IfO has none).

Settings: each task's ``[sac]`` and ``[dac]`` sections (``configs/<Task>.toml``), with their
sources in ``configs/README.md``.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from ifo_bench_agents.adversarial import Discriminator, DiscriminatorConfig, discriminator_loss, transition_features
from ifo_bench_agents.config import Configured, section, task_config
from ifo_bench_agents.networks import ACTIVATIONS, DeterministicPolicy, PolicyMean, RunningNorm, mlp
from ifo_bench_agents.sampling import Batch, Sampler
from ifo_bench_agents.timing import PhaseTimer

if TYPE_CHECKING:
    from ifo_bench.agent import TrainContext
    from ifo_bench.rollout import Policy

LOG_STD_RANGE = (-20.0, 2.0)  # SAC's clamp of the actor's log std
HALF_LOG_2PI = 0.5 * float(np.log(2 * np.pi))


@dataclass(frozen=True)
class SACConfig:
    """Hyperparameters of the soft actor-critic (each task's values: ``configs/<Task>.toml``)."""

    hidden: Sequence[int]
    activation: str
    learning_rate: float  # actor, critics and temperature alike
    linear_lr_decay: bool  # to 0 over the budget, as the RL Zoo's "lin_" schedules
    buffer_size: int
    batch_size: int
    gamma: float
    tau: float  # Polyak step of the target critics
    train_freq: int  # env steps between rounds of updates
    gradient_steps: int  # updates per round
    learning_starts: int  # uniform random actions before the first update
    absorbing_states: bool = True
    record_every: int = 5000  # env steps per learning-curve point

    def __post_init__(self):
        if self.learning_starts < self.batch_size:
            raise ValueError(f"learning_starts ({self.learning_starts}) must be at least batch_size "
                             f"({self.batch_size}): the first update samples a batch from the buffer")


@dataclass(frozen=True)
class InverseActionConfig:
    """OPOLO's inverse-action regularizer (each task's ``[idm]``; sources in ``configs/README.md``)."""

    weight: float  # of the actor's squared distance to I's inferred actions on the demos; 0: off (DACfO)
    decay: bool  # the weight follows the learning rate's linear decay (OPOLO's "decay" runs)
    hidden: Sequence[int]
    activation: str
    learning_rate: float
    l2: float  # weight of 0.5 * ||theta||^2 over I's parameters
    batch_size: int
    pretrain_updates: int  # Adam steps when learning starts (the warm-up's uniform-action data)
    update_every: int  # env steps between I's rounds of training
    updates: int  # Adam steps per round

    def __post_init__(self):
        if self.weight < 0:
            raise ValueError(f"[idm] weight must be >= 0 (0: no regularizer), not {self.weight}")


class Actor(nn.Module):
    """A tanh-squashed Gaussian over actions in [-1, 1], its std a function of the state."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int], activation: str):
        super().__init__()
        self.net = mlp(obs_dim, 2 * act_dim, hidden, activation)
        self.act_dim = act_dim

    @property
    def action_dim(self) -> int:
        return self.act_dim

    def _mean_log_std(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mean, log_std = self.net(obs).chunk(2, dim=-1)
        return mean, log_std.clamp(*LOG_STD_RANGE)

    def sample_with_log_prob(self, obs: torch.Tensor, noise: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Reparameterized actions for ``noise ~ N(0, 1)`` and their log-probabilities
        (the tanh's change of variables, in its numerically stable form)."""
        mean, log_std = self._mean_log_std(obs)
        pre_tanh = mean + log_std.exp() * noise
        # the Gaussian's density at mean + std * noise, in closed form: (pre_tanh - mean) / std is the noise
        log_prob = -(0.5 * noise.pow(2) + log_std + HALF_LOG_2PI).sum(-1)
        log_prob = log_prob - (2 * (np.log(2.0) - pre_tanh - F.softplus(-2 * pre_tanh))).sum(-1)
        return torch.tanh(pre_tanh), log_prob

    def sample(self, obs: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        mean, log_std = self._mean_log_std(obs)
        return torch.tanh(mean + log_std.exp() * torch.randn(mean.shape, generator=generator))

    def mean_action(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self._mean_log_std(obs)[0])


class UniformActions:
    """The warm-up's policy: uniform actions in [-1, 1]."""

    def __init__(self, act_dim: int):
        self.action_dim = act_dim

    def sample(self, obs: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        return torch.rand((len(obs), self.action_dim), generator=generator) * 2 - 1


class EnvActor(nn.Module):
    """The actor on the env's observations, as the sampler runs it and the returned policy
    acts: with absorbing states each observation gets the flag 0 (1 marks the absorbing
    state, which is all zeros besides)."""

    def __init__(self, actor: Actor, absorbing: bool):
        super().__init__()
        self.actor, self.absorbing = actor, absorbing

    @property
    def action_dim(self) -> int:
        return self.actor.act_dim

    def _flagged(self, obs: torch.Tensor) -> torch.Tensor:
        return with_flag(obs, 0.0) if self.absorbing else obs

    def sample(self, obs: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        return self.actor.sample(self._flagged(obs), generator)

    def mean_action(self, obs: torch.Tensor) -> torch.Tensor:
        return self.actor.mean_action(self._flagged(obs))


class CriticPair(nn.Module):
    """SAC's twin Q-networks as one module: each layer's two weight matrices are stacked and
    applied by one batched matrix product, half the operations of two networks. Each member
    starts as :func:`~ifo_bench_agents.networks.mlp` would (``nn.Linear``'s initialization)."""

    def __init__(self, in_dim: int, hidden: Sequence[int], activation: str, members: int = 2):
        super().__init__()
        nets = [[layer for layer in mlp(in_dim, 1, hidden, activation) if isinstance(layer, nn.Linear)]
                for _ in range(members)]
        self.weights = nn.ParameterList(nn.Parameter(torch.stack([net[k].weight.detach().T for net in nets]))
                                        for k in range(len(nets[0])))
        self.biases = nn.ParameterList(nn.Parameter(torch.stack([net[k].bias.detach()[None] for net in nets]))
                                       for k in range(len(nets[0])))
        self.activation = ACTIVATIONS[activation]()

    def forward(self, inputs: torch.Tensor, detached: bool = False) -> torch.Tensor:
        """Each member's Q of ``inputs`` (``[n, in_dim]`` -> ``[members, n]``). ``detached``:
        gradients reach the inputs only (the actor's loss), not the critics' parameters."""
        hidden = inputs.expand(len(self.weights[0]), *inputs.shape)
        last = len(self.weights) - 1
        for k, (weight, bias) in enumerate(zip(self.weights, self.biases, strict=True)):
            if detached:
                weight, bias = weight.detach(), bias.detach()
            hidden = torch.baddbmm(bias, hidden, weight)
            if k < last:
                hidden = self.activation(hidden)
        return hidden.squeeze(-1)


def with_flag(obs, flag: float):
    """``obs`` (a numpy array or tensor, ``[..., d]``) with an absorbing flag column."""
    if isinstance(obs, torch.Tensor):
        return torch.cat([obs, torch.full((*obs.shape[:-1], 1), flag, dtype=obs.dtype)], dim=-1)
    return np.concatenate([obs, np.full((*obs.shape[:-1], 1), flag, dtype=obs.dtype)], axis=-1)


class ReplayBuffer:
    """A ring buffer of transitions ``(s, a, s', done)``; ``done`` marks a termination
    without absorbing states (with them every target bootstraps)."""

    columns = ("obs", "actions", "next_obs", "done")

    def __init__(self, capacity: int, obs_dim: int, act_dim: int):
        self.obs = np.zeros((capacity, obs_dim), np.float32)
        self.actions = np.zeros((capacity, act_dim), np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), np.float32)
        self.done = np.zeros(capacity, np.float32)
        self.capacity, self.size, self.next = capacity, 0, 0

    def add(self, obs: np.ndarray, actions: np.ndarray, next_obs: np.ndarray, done: np.ndarray) -> None:
        rows = (self.next + np.arange(len(obs))) % self.capacity
        if len(obs) > self.capacity:  # only the newest rows fit
            rows, obs, actions, next_obs, done = (x[-self.capacity:] for x in (rows, obs, actions, next_obs, done))
        for name, values in zip(self.columns, (obs, actions, next_obs, done), strict=True):
            getattr(self, name)[rows] = values
        self.next = int(rows[-1] + 1) % self.capacity if len(rows) else self.next
        self.size = min(self.size + len(rows), self.capacity)

    def sample(self, n: int, generator: torch.Generator) -> dict[str, torch.Tensor]:
        idx = torch.randint(self.size, (n,), generator=generator).numpy()
        return {"obs": torch.as_tensor(self.obs[idx]), "actions": torch.as_tensor(self.actions[idx]),
                "next_obs": torch.as_tensor(self.next_obs[idx]), "done": torch.as_tensor(self.done[idx])}

    def state_dict(self) -> dict:
        """The filled part only (a snapshot of a young run stays small)."""
        filled = slice(0, self.size)
        return {"obs": self.obs[filled].copy(), "actions": self.actions[filled].copy(),
                "next_obs": self.next_obs[filled].copy(), "done": self.done[filled].copy(), "next": self.next}

    def load_state_dict(self, state: dict) -> None:
        self.size, self.next = len(state["obs"]), state["next"]
        for name in self.columns:
            getattr(self, name)[: self.size] = state[name]


def replay_transitions(batch: Batch, absorbing: bool) -> tuple[np.ndarray, ...]:
    """A collected batch as replay rows ``(s, a, s', done)``. With absorbing states each
    state gets its flag, a terminal step leads to the absorbing state, and the absorbing
    state's self-loop (action 0) follows it; an episode cut by the time limit bootstraps."""
    obs, actions, next_obs = batch.flat("obs"), batch.flat("actions"), batch.flat("next_obs")
    terminated = batch.flat("terminated")
    actions = np.clip(actions, -1.0, 1.0)
    if not absorbing:
        return obs, actions, next_obs, terminated.astype(np.float32)
    obs, next_obs = with_flag(obs, 0.0), with_flag(next_obs, 0.0)
    absorbing_state = np.zeros(obs.shape[1], np.float32)
    absorbing_state[-1] = 1.0
    terminal = np.flatnonzero(terminated)
    next_obs[terminal] = absorbing_state
    # each terminal step is followed by the absorbing state's self-loop (action 0)
    at = terminal + 1
    obs = np.insert(obs, at, absorbing_state, axis=0)
    actions = np.insert(actions, at, 0.0, axis=0)
    next_obs = np.insert(next_obs, at, absorbing_state, axis=0)
    return obs, actions, next_obs, np.zeros(len(obs), np.float32)


class SoftActorCritic:
    """SAC with twin critics, target critics and an automatically tuned temperature
    (target entropy ``-act_dim``)."""

    def __init__(self, obs_dim: int, act_dim: int, config: SACConfig):
        self.config = config
        self.actor = Actor(obs_dim, act_dim, config.hidden, config.activation)
        self.critics = CriticPair(obs_dim + act_dim, config.hidden, config.activation)
        self.targets = copy.deepcopy(self.critics).requires_grad_(False)
        self.log_alpha = torch.zeros(1, requires_grad=True)
        self.target_entropy = -float(act_dim)
        lr = config.learning_rate
        # fused: one kernel per step for all of a network's parameters (the update is many small operations)
        self.optimizers = {"actor": torch.optim.Adam(self.actor.parameters(), lr=lr, fused=True),
                           "critics": torch.optim.Adam(self.critics.parameters(), lr=lr, fused=True),
                           "alpha": torch.optim.Adam([self.log_alpha], lr=lr)}

    @staticmethod
    def _q(critics: CriticPair, obs: torch.Tensor, actions: torch.Tensor, detached: bool = False) -> torch.Tensor:
        """The smaller of the two Q estimates (clipped double Q)."""
        return critics(torch.cat([obs, actions], dim=-1), detached).min(0).values

    def set_learning_rate(self, lr: float) -> None:
        for optimizer in self.optimizers.values():
            for group in optimizer.param_groups:
                group["lr"] = lr

    def update(self, sample: dict[str, torch.Tensor], rewards: torch.Tensor, generator: torch.Generator,
               actor_penalty: Callable[[Actor], torch.Tensor] | None = None) -> dict[str, float]:
        """One step of the critics, the actor and the temperature; ``actor_penalty``: a term
        added to the actor's loss (a function of the actor: the inverse-action regularizer)."""
        cfg, alpha = self.config, float(self.log_alpha.detach().exp())
        obs, actions, next_obs, done = sample["obs"], sample["actions"], sample["next_obs"], sample["done"]
        with torch.no_grad():
            next_actions, next_log_prob = self.actor.sample_with_log_prob(
                next_obs, torch.randn((len(obs), self.actor.act_dim), generator=generator))
            next_q = self._q(self.targets, next_obs, next_actions) - alpha * next_log_prob
            target = rewards + cfg.gamma * (1.0 - done) * next_q
        q = self.critics(torch.cat([obs, actions], dim=-1))
        critic_loss = (q - target).pow(2).mean(1).sum()  # each critic's mean squared error, summed
        self._step("critics", critic_loss)

        new_actions, log_prob = self.actor.sample_with_log_prob(
            obs, torch.randn((len(obs), self.actor.act_dim), generator=generator))
        actor_loss = (alpha * log_prob - self._q(self.critics, obs, new_actions, detached=True)).mean()
        penalty = actor_penalty(self.actor) if actor_penalty is not None else None
        self._step("actor", actor_loss if penalty is None else actor_loss + penalty)
        alpha_loss = -(self.log_alpha * (log_prob.detach() + self.target_entropy)).mean()
        self._step("alpha", alpha_loss)
        with torch.no_grad():
            for target_param, param in zip(self.targets.parameters(), self.critics.parameters(), strict=True):
                target_param.lerp_(param, cfg.tau)
        logs = {"critic_loss": float(critic_loss.detach()), "actor_loss": float(actor_loss.detach()), "alpha": alpha,
                "entropy": float(-log_prob.detach().mean()), "q": float(target.mean())}
        if penalty is not None:
            logs["actor_penalty"] = float(penalty.detach())
        return logs

    def _step(self, name: str, loss: torch.Tensor) -> None:
        self.optimizers[name].zero_grad()
        loss.backward()
        self.optimizers[name].step()

    def state_dict(self) -> dict:
        return {"actor": self.actor.state_dict(), "critics": self.critics.state_dict(),
                "targets": self.targets.state_dict(), "log_alpha": self.log_alpha.detach().clone(),
                "optimizers": {name: opt.state_dict() for name, opt in self.optimizers.items()}}

    def load_state_dict(self, state: dict) -> None:
        self.actor.load_state_dict(state["actor"])
        self.critics.load_state_dict(state["critics"])
        self.targets.load_state_dict(state["targets"])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        for name, opt in self.optimizers.items():
            opt.load_state_dict(state["optimizers"][name])


class TransitionDiscriminator:
    """D(s, s') on flagged states, trained on replay transitions against the demos'."""

    def __init__(self, expert: np.ndarray, config: DiscriminatorConfig, seed: int):
        self.config, self.expert = config, torch.as_tensor(expert)
        self.model = Discriminator(expert.shape[1], config)
        self.optimizer = torch.optim.Adam(self.model.net.parameters(), lr=config.learning_rate)
        self.generator = torch.Generator().manual_seed(seed + 2)

    def update(self, replay: ReplayBuffer) -> dict[str, float]:
        logs: dict[str, float] = {}
        for _ in range(self.config.updates_per_iteration):
            sample = replay.sample(self.config.batch_size, self.generator)
            imitator = torch.cat([sample["obs"], sample["next_obs"]], dim=-1)
            expert = self.expert[torch.randint(len(self.expert), (self.config.batch_size,), generator=self.generator)]
            loss, logs = discriminator_loss(self.model, expert, imitator, self.config)
            self.optimizer.zero_grad()
            loss.backward()
            self.optimizer.step()
        return logs

    @torch.no_grad()
    def rewards(self, sample: dict[str, torch.Tensor]) -> torch.Tensor:
        return -self.model.logits(torch.cat([sample["obs"], sample["next_obs"]], dim=-1))

    def state_dict(self) -> dict:
        return {"model": self.model.state_dict(), "optimizer": self.optimizer.state_dict(),
                "generator": self.generator.get_state()}

    def load_state_dict(self, state: dict) -> None:
        self.model.load_state_dict(state["model"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.generator.set_state(state["generator"])


class InverseActionModel:
    """I(s, s') -> a, an MLP on running-standardized states fitted to the agent's own replay
    transitions (OPOLO's inverse model: squared error plus an L2 penalty); the absorbing
    state's transitions are left out (its self-loop's action means nothing, and a state
    followed by it shows nothing of the action). ``absorbing``: the replay's states carry the
    absorbing flag (last column), which I does not see."""

    def __init__(self, state_dim: int, act_dim: int, config: InverseActionConfig, absorbing: bool, seed: int):
        self.config, self.absorbing = config, absorbing
        self.norm = RunningNorm(state_dim)
        self.net = mlp(2 * state_dim, act_dim, config.hidden, config.activation)
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=config.learning_rate)
        self.generator = torch.Generator().manual_seed(seed + 3)

    def _inputs(self, states: torch.Tensor, next_states: torch.Tensor) -> torch.Tensor:
        return torch.cat([self.norm(states), self.norm(next_states)], dim=-1)

    def update(self, replay: ReplayBuffer, steps: int) -> dict[str, float]:
        """``steps`` Adam steps on replay batches; the last batch's prediction loss."""
        loss = torch.tensor(float("nan"))
        for _ in range(steps):
            sample = replay.sample(self.config.batch_size, self.generator)
            states, actions, next_states = sample["obs"], sample["actions"], sample["next_obs"]
            if self.absorbing:
                real = (states[:, -1] == 0) & (next_states[:, -1] == 0)
                states, actions, next_states = states[real, :-1], actions[real], next_states[real, :-1]
            if not len(states):
                continue
            self.norm.update(torch.cat([states, next_states]).numpy())
            loss = (self.net(self._inputs(states, next_states)) - actions).pow(2).mean()
            l2 = sum(parameter.pow(2).sum() for parameter in self.net.parameters())
            self.optimizer.zero_grad()
            (loss + 0.5 * self.config.l2 * l2).backward()
            self.optimizer.step()
        return {"inverse_loss": float(loss.detach())}

    @torch.no_grad()
    def infer(self, states: torch.Tensor, next_states: torch.Tensor) -> torch.Tensor:
        """The actions I infers for ``s -> s'`` (unflagged states), clipped to the action bounds."""
        return self.net(self._inputs(states, next_states)).clamp(-1.0, 1.0)

    def state_dict(self) -> dict:
        return {"norm": self.norm.state_dict(), "net": self.net.state_dict(), "optimizer": self.optimizer.state_dict(),
                "generator": self.generator.get_state()}

    def load_state_dict(self, state: dict) -> None:
        self.norm.load_state_dict(state["norm"])
        self.net.load_state_dict(state["net"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.generator.set_state(state["generator"])


class InverseActionRegularizer:
    """OPOLO's regularizer of the actor: on a batch of demo transitions ``(s, s')``, the mean
    squared distance of the actor's mean action at ``s`` to ``I(s, s')``, times ``weight``."""

    def __init__(self, model: InverseActionModel, expert_states: np.ndarray, expert_next_states: np.ndarray):
        self.model = model
        self.states, self.next_states = torch.as_tensor(expert_states), torch.as_tensor(expert_next_states)

    def penalty(self, weight: float, batch_size: int) -> Callable[[Actor], torch.Tensor]:
        """The actor's penalty on a fresh batch of demo transitions (drawn with I's generator)."""
        idx = torch.randint(len(self.states), (batch_size,), generator=self.model.generator)
        states, next_states = self.states[idx], self.next_states[idx]
        targets = self.model.infer(states, next_states)
        actor_states = with_flag(states, 0.0) if self.model.absorbing else states

        def penalty(actor: Actor) -> torch.Tensor:
            return weight * (actor.mean_action(actor_states) - targets).pow(2).mean()

        return penalty


def expert_transitions(context: TrainContext, absorbing: bool) -> np.ndarray:
    """The demos' ``(s, s')`` pairs, flagged as non-absorbing (the demos never terminate)."""
    states, next_states = expert_state_pairs(context)
    if absorbing:
        states, next_states = with_flag(states, 0.0), with_flag(next_states, 0.0)
    return transition_features(states, next_states)


def expert_state_pairs(context: TrainContext) -> tuple[np.ndarray, np.ndarray]:
    """The demos' states ``s`` and their successors ``s'``, each demo's transitions in order."""
    observations = [demo.observations.astype(np.float32) for demo in context.demos]
    return np.concatenate([obs[:-1] for obs in observations]), np.concatenate([obs[1:] for obs in observations])


def train_dacfo(context: TrainContext, name: str) -> DeterministicPolicy:
    """Rounds until the budget is spent: collect ``train_freq`` steps; every ``update_every``
    rounds (``[dac]``) ``updates_per_iteration`` steps of D; with the inverse-action
    regularizer (``[idm] weight > 0``) I's training every ``update_every`` env steps; then
    ``gradient_steps`` SAC updates on D's reward. Return the actor's mean action."""
    config = task_config(context.task, context.obs_type)
    cfg = section(config, "sac", SACConfig)
    d_config = section(config, "dac", DiscriminatorConfig)
    idm_config = section(config, "idm", InverseActionConfig)
    if context.obs_type == "pixels":
        raise ValueError(f"{name} runs on the low-dim tasks only (its pixel variant is not built yet)")
    if context.steps_left < cfg.learning_starts + cfg.train_freq:
        raise ValueError(f"{name} needs at least {cfg.learning_starts + cfg.train_freq:,} env steps (learning_starts "
                         f"+ train_freq), but only {context.steps_left:,} of the budget are left")
    torch.set_num_threads(1)
    torch.manual_seed(context.seed)
    timer = PhaseTimer()
    env = context.make_env()
    state_dim, act_dim = context.observation_space.shape[0], context.action_space.shape[0]
    obs_dim = state_dim + int(cfg.absorbing_states)
    agent = SoftActorCritic(obs_dim, act_dim, cfg)
    discriminator = TransitionDiscriminator(expert_transitions(context, cfg.absorbing_states), d_config, context.seed)
    replay = ReplayBuffer(cfg.buffer_size, obs_dim, act_dim)
    regularizer = None
    if idm_config.weight > 0:
        inverse = InverseActionModel(state_dim, act_dim, idm_config, cfg.absorbing_states, context.seed)
        regularizer = InverseActionRegularizer(inverse, *expert_state_pairs(context))
    sampler = Sampler([env], context.seed, timer)
    generator = torch.Generator().manual_seed(context.seed + 1)
    explorer, acting = UniformActions(act_dim), EnvActor(agent.actor, cfg.absorbing_states)
    logs: dict[str, list[float]] = {}
    d_logs: dict[str, float] = {}  # D's last update's (each curve point has them, though D trains less often)
    idm_logs: dict[str, float] = {}
    last_record, learning_rounds, last_inverse_fit = 0, 0, -1

    def snapshot() -> dict:
        return {"agent": agent.state_dict(), "discriminator": discriminator.state_dict(), "replay":
                replay.state_dict(), "sampler": sampler.state_dict(), "generator": generator.get_state(),
                "last_record": last_record, "learning_rounds": learning_rounds, "d_logs": d_logs,
                "timer": dict(timer.seconds), "last_inverse_fit": last_inverse_fit, "idm_logs": idm_logs,
                "inverse": regularizer.model.state_dict() if regularizer is not None else None}

    resumed = context.restore_snapshot()
    if resumed is not None:
        agent.load_state_dict(resumed["agent"])
        discriminator.load_state_dict(resumed["discriminator"])
        replay.load_state_dict(resumed["replay"])
        sampler.load_state_dict(resumed["sampler"])
        generator.set_state(resumed["generator"])
        last_record, learning_rounds, d_logs = resumed["last_record"], resumed["learning_rounds"], resumed["d_logs"]
        timer.seconds.update(resumed["timer"])
        last_inverse_fit, idm_logs = resumed["last_inverse_fit"], resumed["idm_logs"]
        if regularizer is not None:
            regularizer.model.load_state_dict(resumed["inverse"])
    while context.steps_left >= cfg.train_freq:
        warming_up = context.steps_used < cfg.learning_starts
        batch = sampler.collect(explorer if warming_up else acting, cfg.train_freq)
        replay.add(*replay_transitions(batch, cfg.absorbing_states))
        if context.steps_used < cfg.learning_starts:
            continue
        lr_scale = context.steps_left / context.budget if cfg.linear_lr_decay else 1.0
        if cfg.linear_lr_decay:
            agent.set_learning_rate(cfg.learning_rate * lr_scale)
        if learning_rounds % d_config.update_every == 0:
            with timer("discriminator"):
                d_logs = discriminator.update(replay)
        if regularizer is not None and (last_inverse_fit < 0 or
                                        context.steps_used - last_inverse_fit >= idm_config.update_every):
            with timer("inverse_model"):  # a long first fit on the warm-up's data, as OPOLO's
                idm_logs = regularizer.model.update(
                    replay, idm_config.pretrain_updates if last_inverse_fit < 0 else idm_config.updates)
            last_inverse_fit = context.steps_used
        learning_rounds += 1
        weight = idm_config.weight * (lr_scale if idm_config.decay else 1.0)
        for _ in range(cfg.gradient_steps):
            with timer("update"):
                sample = replay.sample(cfg.batch_size, generator)
                rewards = discriminator.rewards(sample)
                penalty = regularizer.penalty(weight, idm_config.batch_size) if regularizer is not None else None
                for key, value in {**agent.update(sample, rewards, generator, penalty),
                                   "learned_reward": float(rewards.mean())}.items():
                    logs.setdefault(key, []).append(value)
        if context.steps_used - last_record >= cfg.record_every:
            means = {key: float(np.mean(values)) for key, values in logs.items()}
            context.record_progress(**d_logs, **idm_logs, **means, **timer.summary())
            logs, last_record = {}, context.steps_used
            context.checkpoint(snapshot)
    context.logger.info("%s done after %d env steps; time split %s", name, context.steps_used, timer.summary())
    return DeterministicPolicy(PolicyMean(acting))


class DACfO(Configured):
    """Discriminator-Actor-Critic from observation: SAC on ``-logit D(s, s')`` with absorbing
    states (Kostrikov et al. 2019; the state-only form is OPOLO's DACfO baseline, Zhu et al. 2020)."""

    name = "dacfo"
    version = "1.0"
    sections = ("sac", "dac", "idm")

    def train(self, context: TrainContext) -> Policy:
        return train_dacfo(context, self.name)
