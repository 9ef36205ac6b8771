"""The policy-optimization core shared by GAIfO, GAIL and TCN: TRPO (the paper's) or PPO,
on a reward given by a pluggable reward model.

The loop is the paper's Algorithm 1 with the reward model left open: each iteration
collects a batch with the current policy, lets the reward model learn from it (GAIfO/GAIL:
one discriminator update), relabels the batch with the model's rewards and takes one
policy step. The environment's own reward is never used for learning (an IfO agent's env
returns a constant; the harness records the training episodes' true returns as the run's
learning curve).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np
import torch
from torch.distributions import Normal, kl_divergence

from ifo_bench_agents.config import section, task_config
from ifo_bench_agents.iterates import RETURNED_POLICIES, IterateChoice
from ifo_bench_agents.mlp_gradients import SquaredErrorGradients
from ifo_bench_agents.networks import DeterministicPolicy, GaussianPolicy, PolicyMean, RunningNorm, ValueFunction
from ifo_bench_agents.sampling import Batch, Sampler
from ifo_bench_agents.timing import PhaseTimer
from ifo_bench_agents.vision import scaled

if TYPE_CHECKING:
    from ifo_bench.agent import TrainContext


@dataclass(frozen=True)
class RLConfig:
    """Hyperparameters of the core (each task's values: ``configs/<Task>.toml``)."""

    algorithm: str  # "trpo" (the paper's) or "ppo"
    n_envs: int
    steps_per_iteration: int  # summed over the envs
    gamma: float
    gae_lambda: float
    policy_hidden: Sequence[int]
    value_hidden: Sequence[int]
    activation: str
    log_std_init: float
    normalize_obs: bool
    entropy_coef: float
    value_lr: float
    value_epochs: int
    minibatch_size: int
    # Scale the learning reward by the running std of the discounted return (as the RL
    # Zoo's VecNormalize), clipped at +-reward_clip; no mean is subtracted, so a positive
    # reward (e.g. -log D) stays positive.
    normalize_rewards: bool = False
    reward_clip: float = 10.0
    # TRPO
    max_kl: float = 0.01
    cg_iters: int = 10
    cg_damping: float = 0.1
    line_search_steps: int = 10
    # The fraction of the batch that the Fisher-vector products see (TRPO's paper uses 10%
    # for its large Atari batches); 1.0 is the whole batch (the low-dim setting)
    fisher_subsample: float = 1.0
    # How the Fisher-vector products are computed: "autograd" (the KL's Hessian by double
    # backward: the low-dim setting) or "analytic" (TRPO's paper's J^T M J: no second-order
    # pass through the network, several times cheaper on the paper's CNN)
    fisher_product: str = "autograd"
    # PPO
    ppo_lr: float = 3e-4
    ppo_epochs: int = 10
    ppo_clip: float = 0.2
    ppo_max_grad_norm: float = 0.5  # gradient-norm clip of each PPO minibatch step
    # Late-training stability (issue 29; off by default, the paper's setting):
    max_kl_final: float | None = None  # TRPO's max_kl decays linearly to this over the budget (PPO: unused, as max_kl)
    returned_policy: str = "final"  # "final", "tail_average" or "best_ranked" (agents/iterates.py)
    tail_fraction: float = 0.25  # the share of the budget whose last iterates are averaged or ranked
    rank_window: int = 10  # best_ranked: iterations whose imitation gaps are averaged

    def __post_init__(self):
        if self.algorithm not in ("trpo", "ppo"):
            raise ValueError(f"algorithm must be 'trpo' or 'ppo', not {self.algorithm!r}")
        if self.fisher_product not in ("autograd", "analytic"):
            raise ValueError(f"fisher_product must be 'autograd' or 'analytic', not {self.fisher_product!r}")
        if not 0 < self.fisher_subsample <= 1:
            raise ValueError(f"fisher_subsample must be in (0, 1], not {self.fisher_subsample}")
        if self.returned_policy not in RETURNED_POLICIES:
            raise ValueError(f"returned_policy must be one of {RETURNED_POLICIES}, not {self.returned_policy!r}")
        if not 0 < self.tail_fraction <= 1 or self.rank_window < 1:
            raise ValueError(f"tail_fraction must be in (0, 1] and rank_window >= 1, not {self.tail_fraction} and "
                             f"{self.rank_window}")
        if self.max_kl_final is not None and not 0 < self.max_kl_final:
            raise ValueError(f"max_kl_final must be > 0, not {self.max_kl_final}")
        if self.steps_per_iteration % self.n_envs:
            raise ValueError(f"steps_per_iteration ({self.steps_per_iteration}) must be a multiple of n_envs "
                             f"({self.n_envs})")


class RewardModel(Protocol):
    """What an imitation method plugs into the core."""

    def update(self, batch: Batch) -> dict[str, float]:
        """Learn from the imitator's latest batch (e.g. one discriminator step); return logs."""

    def rewards(self, batch: Batch) -> np.ndarray:
        """The learning reward of every transition, shaped ``[T, n_envs]``."""

    def state_dict(self) -> dict:
        """What the model learned and carries between iterations (for snapshots)."""

    def load_state_dict(self, state: dict) -> None:
        """Restore what :meth:`state_dict` gave."""


class ReturnScaler:
    """Divides rewards by the running standard deviation of each env's discounted return,
    then clips them at ``+-clip`` (the reward half of the RL Zoo's VecNormalize)."""

    def __init__(self, n_envs: int, gamma: float, clip: float):
        self.gamma, self.clip = gamma, clip
        self.returns = np.zeros(n_envs)
        self.stats = RunningNorm(1)

    def __call__(self, rewards: np.ndarray, episode_ends: np.ndarray) -> np.ndarray:
        discounted = np.empty(rewards.shape, dtype=np.float64)
        for t in range(len(rewards)):
            self.returns = self.returns * self.gamma + rewards[t]
            discounted[t] = self.returns
            self.returns[episode_ends[t]] = 0.0
        self.stats.update(discounted.reshape(-1, 1))
        std = float(np.sqrt(float(self.stats.var[0]) + 1e-8))
        return np.clip(rewards / std, -self.clip, self.clip).astype(np.float32)

    def state_dict(self) -> dict:
        return {"returns": self.returns.copy(), "stats": self.stats.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.returns = state["returns"].copy()
        self.stats.load_state_dict(state["stats"])


def gae(rewards, values, next_values, terminated, done, gamma: float, lam: float) -> np.ndarray:
    """Generalized advantage estimates over ``[T, n]`` arrays: bootstrap from ``V(s')``
    unless the episode terminated; the recursion stops at every episode or batch end."""
    deltas = rewards + gamma * next_values * (1.0 - terminated) - values
    advantages = np.zeros_like(deltas)
    running = np.zeros(deltas.shape[1], dtype=deltas.dtype)
    for t in reversed(range(len(deltas))):
        running = deltas[t] + gamma * lam * (1.0 - done[t]) * running
        advantages[t] = running
    return advantages


def _flat(tensors) -> torch.Tensor:
    return torch.cat([t.reshape(-1) for t in tensors])


def _set_flat(params, flat: torch.Tensor) -> None:
    offset = 0
    for p in params:
        p.data.copy_(flat[offset: offset + p.numel()].view_as(p))
        offset += p.numel()


def kl_hessian_product(kl: torch.Tensor, params: list[torch.nn.Parameter],
                       damping: float) -> Callable[[torch.Tensor], torch.Tensor]:
    """``v -> (H + damping I) v``, ``H`` the Hessian of ``kl`` (at the old policy: the Fisher
    matrix) by double backward; the KL's gradient graph is built once for all products."""
    grads = _flat(torch.autograd.grad(kl, params, create_graph=True))

    def product(v: torch.Tensor) -> torch.Tensor:
        return _flat(torch.autograd.grad(grads @ v, params, retain_graph=True)) + damping * v
    return product


def gaussian_fisher_product(policy: GaussianPolicy, obs: torch.Tensor,
                            damping: float) -> Callable[[torch.Tensor], torch.Tensor]:
    """``v -> (F + damping I) v``, ``F`` the Fisher matrix of the diagonal Gaussian policy at
    its current parameters over ``obs``, computed analytically as TRPO's paper does
    (Schulman et al. 2015, App. C.1): ``F = J^T M J / N`` for the mean's parameters (``J``
    the Jacobian of the mean actions, ``M = diag(1 / std^2)``) and 2 on each log std, with
    no cross terms. ``J v`` is one forward-mode pass, ``J^T u`` one backward pass: no
    second-order pass through the network (on the paper's CNN several times cheaper than
    :func:`kl_hessian_product`; the same matrix up to rounding, so not the same run bit for bit)."""
    params = list(policy.parameters())
    names, mean_params = zip(*policy.mean_net.named_parameters(), strict=True)
    in_mean = {id(p) for p in mean_params}
    inputs = policy.obs_norm(obs)
    mean = policy.mean_net(inputs)  # its graph serves every product's J^T u
    precision = (-2 * policy.log_std.detach()).exp() / len(obs)

    def mean_of(*values: torch.Tensor) -> torch.Tensor:
        return torch.func.functional_call(policy.mean_net, dict(zip(names, values, strict=True)), (inputs,))

    def product(v: torch.Tensor) -> torch.Tensor:
        pieces = dict(zip(map(id, params), torch.split(v, [p.numel() for p in params]), strict=True))
        tangents = tuple(pieces[id(p)].view_as(p) for p in mean_params)
        with warnings.catch_warnings():  # torch 2.13's own forward-mode decompositions call its deprecated jit
            warnings.filterwarnings("ignore", "`torch.jit.script` is deprecated", DeprecationWarning)
            jv = torch.func.jvp(mean_of, tuple(p.detach() for p in mean_params), tangents)[1]
        jtu = iter(torch.autograd.grad(mean, mean_params, grad_outputs=jv * precision, retain_graph=True))
        # params and mean_params list the mean's parameters in the same order; the rest are the log stds
        return _flat(next(jtu) if id(p) in in_mean else 2.0 * pieces[id(p)] for p in params) + damping * v
    return product


def conjugate_gradient(matvec, b: torch.Tensor, iters: int, tol: float = 1e-10) -> torch.Tensor:
    """Approximately solve ``A x = b`` for symmetric positive-definite ``A`` given ``matvec``."""
    x, r = torch.zeros_like(b), b.clone()
    p, rr = r.clone(), r @ r
    for _ in range(iters):
        ap = matvec(p)
        alpha = rr / (p @ ap)
        x += alpha * p
        r -= alpha * ap
        new_rr = r @ r
        if new_rr < tol:
            break
        p = r + new_rr / rr * p
        rr = new_rr
    return x


class PolicyOptimizer:
    """One policy (and value function) and its update rule."""

    def __init__(self, obs_shape: Sequence[int] | int, act_dim: int, config: RLConfig):
        self.config = config
        self.policy = GaussianPolicy(obs_shape, act_dim, config.policy_hidden, config.activation,
                                     config.log_std_init, config.normalize_obs)
        self.value = ValueFunction(obs_shape, config.value_hidden, config.activation, self.policy.obs_norm)
        self.value_optimizer = torch.optim.Adam(self.value.net.parameters(), lr=config.value_lr, foreach=True)
        if config.algorithm == "ppo":
            self.policy_optimizer = torch.optim.Adam(self.policy.parameters(), lr=config.ppo_lr)

    def deterministic_policy(self) -> DeterministicPolicy:
        return DeterministicPolicy(PolicyMean(self.policy))

    def state_dict(self) -> dict:
        """The policy, the value function (with the shared observation statistics) and their optimizers."""
        state = {"policy": self.policy.state_dict(), "value": self.value.state_dict(),
                 "value_optimizer": self.value_optimizer.state_dict()}
        if self.config.algorithm == "ppo":
            state["policy_optimizer"] = self.policy_optimizer.state_dict()
        return state

    def load_state_dict(self, state: dict) -> None:
        self.policy.load_state_dict(state["policy"])
        self.value.load_state_dict(state["value"])
        self.value_optimizer.load_state_dict(state["value_optimizer"])
        if self.config.algorithm == "ppo":
            self.policy_optimizer.load_state_dict(state["policy_optimizer"])

    def update(self, batch: Batch, rewards: np.ndarray, generator: torch.Generator,
               max_kl: float | None = None) -> dict[str, float]:
        """One policy step (TRPO's within ``max_kl``, the config's unless given) and the value fit."""
        cfg = self.config
        # frames scaled once here, not again in each of the step's and the value fit's passes
        obs, next_obs = scaled(torch.as_tensor(batch.flat("obs"))), torch.as_tensor(batch.flat("next_obs"))
        actions = torch.as_tensor(batch.flat("actions"))
        with torch.no_grad():
            shape = batch.env_rewards.shape
            values = self.value(obs).numpy().reshape(shape)
            next_values = self.value(next_obs).numpy().reshape(shape)
        advantages = gae(rewards.astype(np.float32), values, next_values, batch.terminated.astype(np.float32),
                         batch.done.astype(np.float32), cfg.gamma, cfg.gae_lambda)
        returns = torch.as_tensor((advantages + values).reshape(-1))
        adv = torch.as_tensor(advantages.reshape(-1))
        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        if cfg.algorithm == "trpo":
            logs = self._trpo_step(obs, actions, adv, generator, cfg.max_kl if max_kl is None else max_kl)
        else:
            logs = self._ppo_epochs(obs, actions, adv, generator)
        logs["value_loss"] = self._fit_value(obs, returns, generator)
        logs["policy_std"] = float(self.policy.log_std.detach().exp().mean())
        self.policy.obs_norm.update(batch.flat("obs"))  # after the step: the step's ratios start at 1
        return logs

    def _surrogate(self, dist: Normal, actions, adv, old_log_probs) -> torch.Tensor:
        ratio = torch.exp(dist.log_prob(actions).sum(-1) - old_log_probs)
        return (ratio * adv).mean() + self.config.entropy_coef * dist.entropy().sum(-1).mean()

    def _trpo_step(self, obs, actions, adv, generator, max_kl: float) -> dict[str, float]:
        cfg = self.config
        params = list(self.policy.parameters())
        # One forward pass of the batch serves the policy that collected it (the old
        # distribution, its log-probabilities) and the surrogate's gradient.
        dist = self.policy.distribution(obs)
        old = Normal(dist.mean.detach().clone(), dist.stddev.detach().clone(), validate_args=False)
        old_log_probs = old.log_prob(actions).sum(-1)

        surrogate = self._surrogate(dist, actions, adv, old_log_probs)
        gradient = _flat(torch.autograd.grad(surrogate, params))
        subset: slice | torch.Tensor = slice(None)
        if cfg.fisher_subsample < 1:
            subset = torch.randperm(len(obs), generator=generator)[: max(1, int(cfg.fisher_subsample * len(obs)))]
        if cfg.fisher_product == "analytic":
            fisher_vector = gaussian_fisher_product(self.policy, obs[subset], cfg.cg_damping)
        else:
            reference = Normal(old.mean[subset], old.stddev[subset], validate_args=False)
            kl = kl_divergence(reference, self.policy.distribution(obs[subset])).sum(-1).mean()
            fisher_vector = kl_hessian_product(kl, params, cfg.cg_damping)
        direction = conjugate_gradient(fisher_vector, gradient, cfg.cg_iters)
        step = direction * torch.sqrt(2 * max_kl / (direction @ fisher_vector(direction) + 1e-12))
        start = _flat(p.data for p in params)
        with torch.no_grad():
            for fraction in 0.5 ** np.arange(cfg.line_search_steps):
                _set_flat(params, start + fraction * step)
                candidate = self.policy.distribution(obs)  # one pass for both the gain and the KL
                improvement = float(self._surrogate(candidate, actions, adv, old_log_probs) - surrogate)
                divergence = float(kl_divergence(old, candidate).sum(-1).mean())
                if divergence <= 1.5 * max_kl and improvement > 0:
                    return {"kl": divergence, "surrogate_gain": improvement, "step_fraction": float(fraction)}
            _set_flat(params, start)  # no acceptable step: keep the old policy
        return {"kl": 0.0, "surrogate_gain": 0.0, "step_fraction": 0.0}

    def _minibatches(self, n: int, generator: torch.Generator):
        order = torch.randperm(n, generator=generator)
        for start in range(0, n, self.config.minibatch_size):
            yield order[start: start + self.config.minibatch_size]

    def _ppo_epochs(self, obs, actions, adv, generator) -> dict[str, float]:
        cfg = self.config
        with torch.no_grad():
            old_log_probs = self.policy.log_prob(obs, actions)  # the policy that collected the batch
        for _ in range(cfg.ppo_epochs):
            for idx in self._minibatches(len(obs), generator):
                dist = self.policy.distribution(obs[idx])
                ratio = torch.exp(dist.log_prob(actions[idx]).sum(-1) - old_log_probs[idx])
                clipped = torch.clamp(ratio, 1 - cfg.ppo_clip, 1 + cfg.ppo_clip)
                loss = -torch.min(ratio * adv[idx], clipped * adv[idx]).mean()
                loss = loss - cfg.entropy_coef * dist.entropy().sum(-1).mean()
                self.policy_optimizer.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(self.policy.parameters(), cfg.ppo_max_grad_norm)
                self.policy_optimizer.step()
        with torch.no_grad():
            log_ratio = self.policy.log_prob(obs, actions) - old_log_probs
            approx_kl = float(((log_ratio.exp() - 1) - log_ratio).mean())
        return {"kl": approx_kl}

    def _fit_value(self, obs, returns, generator) -> float:
        loss = torch.tensor(0.0)
        with torch.no_grad():  # normalized once: the statistics stay fixed during the fit
            inputs = self.value.obs_norm(obs)
        # an MLP's gradients by the written-out backward pass (autograd's bit for bit, cheaper); a CNN's by autograd
        written_out = SquaredErrorGradients.of(self.value.net)
        for _ in range(self.config.value_epochs):
            for idx in self._minibatches(len(obs), generator):
                self.value_optimizer.zero_grad()
                if written_out is not None:
                    loss = written_out(inputs[idx], returns[idx])
                else:
                    loss = ((self.value.net(inputs[idx]).squeeze(-1) - returns[idx]) ** 2).mean()
                    loss.backward()
                self.value_optimizer.step()
        return float(loss.detach())


def trust_region(config: RLConfig, steps_before_batch: int, budget: int) -> float | None:
    """TRPO's KL limit for a batch collected after ``steps_before_batch`` env steps, where
    ``max_kl_final`` makes it decay linearly over ``budget``; ``None`` (the config's
    constant ``max_kl``, or PPO, which has no trust region) otherwise."""
    if config.max_kl_final is None or config.algorithm != "trpo":
        return None
    return config.max_kl + (config.max_kl_final - config.max_kl) * (steps_before_batch / budget)


def core_config(context: TrainContext, variant: str | None = None) -> RLConfig:
    """The core's settings for ``context``'s task: its ``[rl]`` section (with the options of
    ``[variants.<variant>]``)."""
    return section(task_config(context.task, context.obs_type), "rl", RLConfig, variant)


def require_one_iteration(context: TrainContext, config: RLConfig, name: str) -> None:
    """Raise, with the numbers, unless the budget left holds one iteration of the core:
    agents that learn a reward first (TCN's embedding) call it before that work."""
    if context.steps_left < config.steps_per_iteration:
        raise ValueError(
            f"{name} needs at least one iteration of {config.steps_per_iteration:,} env steps "
            f"(steps_per_iteration), but only {context.steps_left:,} of the budget are left"
        )


def train_on_learned_reward(context: TrainContext, reward_model: RewardModel, name: str, variant: str | None = None,
                            timer: PhaseTimer | None = None,
                            reward_phase: str = "reward_model") -> DeterministicPolicy:
    """Run the core, configured by the task's ``[rl]`` section (with the options of
    ``[variants.<variant>]``), until the env-step budget is spent; return the deterministic policy.

    Every iteration logs to ``context.logger`` and records a learning-curve point
    (``context.record_progress``: the losses; the harness adds the mean true return of the
    training episodes that ended in the iteration).
    ``timer`` carries phases the agent timed before (e.g. TCN's embedding) into the split
    that the final log line of ``name`` reports.
    """
    config = core_config(context, variant)
    require_one_iteration(context, config, name)  # before the envs are built
    timer = timer if timer is not None else PhaseTimer()
    torch.set_num_threads(1)  # networks this small only lose from intra-op threads
    torch.manual_seed(context.seed)  # network initialization: the run is a function of its seed
    envs = [context.make_env() for _ in range(config.n_envs)]
    obs_shape, act_dim = context.observation_space.shape, context.action_space.shape[0]
    optimizer = PolicyOptimizer(obs_shape, act_dim, config)
    sampler = Sampler(envs, context.seed, timer)
    generator = torch.Generator().manual_seed(context.seed + 1)
    scaler = ReturnScaler(config.n_envs, config.gamma, config.reward_clip) if config.normalize_rewards else None
    steps_per_env = config.steps_per_iteration // config.n_envs
    iteration = 0
    iterates = IterateChoice(config.returned_policy, config.tail_fraction, config.rank_window, context.budget)

    def snapshot() -> dict:
        state = {"optimizer": optimizer.state_dict(), "sampler": sampler.state_dict(), "reward_model":
                 reward_model.state_dict(), "generator": generator.get_state(), "iteration": iteration,
                 "scaler": scaler.state_dict() if scaler is not None else None, "timer": dict(timer.seconds)}
        if config.returned_policy != "final":
            state["iterates"] = iterates.state_dict()
        return state

    resumed = context.restore_snapshot()  # an interrupted run goes on from its newest snapshot
    if resumed is not None:
        optimizer.load_state_dict(resumed["optimizer"])
        sampler.load_state_dict(resumed["sampler"])
        reward_model.load_state_dict(resumed["reward_model"])
        generator.set_state(resumed["generator"])
        iteration = resumed["iteration"]
        if scaler is not None:
            scaler.load_state_dict(resumed["scaler"])
        timer.seconds.update(resumed["timer"])
        if config.returned_policy != "final":
            iterates.load_state_dict(resumed["iterates"])
    while context.steps_left >= config.steps_per_iteration:
        batch = sampler.collect(optimizer.policy, steps_per_env)
        with timer(reward_phase):
            reward_logs = reward_model.update(batch)
            rewards = reward_model.rewards(batch)
        learned_reward = float(rewards.mean())
        iterates.observe_collector(optimizer.policy, context.steps_used, reward_logs)
        if scaler is not None:
            rewards = scaler(rewards, batch.episode_ends)
        max_kl = trust_region(config, context.steps_used - config.steps_per_iteration, context.budget)
        kl_logs = {} if max_kl is None else {"max_kl": max_kl}
        with timer("update"):  # "policy" is the sampler's forward passes
            policy_logs = optimizer.update(batch, rewards, generator, max_kl)
        iterates.observe_update(optimizer.policy, context.steps_used)
        iteration += 1
        metrics = {**reward_logs, **policy_logs, **kl_logs, "learned_reward": learned_reward}
        context.record_progress(**metrics, **timer.summary())
        context.checkpoint(snapshot)  # at most every few minutes (the harness decides)
        if iteration % 10 == 0:
            context.logger.info("iteration %d, %d steps: %s", iteration, context.steps_used,
                                {k: round(v, 3) for k, v in metrics.items()})
    context.logger.info("%s done after %d env steps; time split %s", name, context.steps_used, timer.summary())
    context.logger.info("%s returns %s", name, iterates.describe())
    iterates.returned(optimizer.policy)
    return optimizer.deterministic_policy()
