"""Why GAIfO stalls near 0.7 on the swing-up (issue 29, Deliver 2): what tells the imitator's
transitions from the expert's, feature by feature, and what D keys on.

Trains GAIfO (the shipped settings, or ``--set`` options over them) on a tuning seed for the
quick protocol's budget, in this process, keeping its discriminator; then rolls out the final
deterministic policy for 10 episodes and compares its transitions (s, s') with the 10 demos'
on each observation feature (x, vx, cos theta, sin theta, theta_dot, and each one's change
s' - s): how well that feature alone separates the two (AUC, 0.5 = not at all), the
feature's mean in each, and D's input-gradient per feature (times the feature's std: how
much D's logit moves for a typical change of it). The same rollouts with the stochastic
training policy (the mean plus its Gaussian noise: what the learning curve's training score
measures): its score and D on its transitions. For each policy, how well the learned reward
``-log D(s, s')`` ranks the imitator's own transitions as the task's reward does (Spearman
correlation over the steps: the signal the policy gradient gets). Prints a Markdown table and
writes the numbers to ``scripts/tuning_runs/swingup-plateau-<label>-seed<S>.json``::

    python scripts/swingup_plateau.py --seed 103 --label d5        # the shipped settings (2.1: 5 D steps), ~2 min
    python scripts/swingup_plateau.py --seed 103 --label 2.0 --set adversarial.updates_per_iteration=10   # 2.0's
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path

import gymnasium as gym
import numpy as np
import pandas as pd
import torch

import ifo_bench
from ifo_bench.agent import TrainContext
from ifo_bench.config_options import command_line_options
from ifo_bench.demos import load_demos
from ifo_bench.protocol import PROTOCOLS
from ifo_bench.scoring import normalized_score
from ifo_bench_agents import adversarial, policy_optimization
from ifo_bench_agents.config import overridden

ENV_ID = "IfO/InvertedPendulumSwingup-v0"
FEATURES = ["x", "vx", "cos_theta", "sin_theta", "theta_dot"]
OUT = Path(__file__).resolve().parent / "tuning_runs"


def auc(expert: np.ndarray, imitator: np.ndarray) -> float:
    """P(imitator value > expert value) + half the ties: 0.5 where the feature alone cannot tell."""
    both = np.concatenate([expert, imitator])
    ranks = np.empty(len(both))
    ranks[np.argsort(both, kind="mergesort")] = np.arange(1, len(both) + 1)
    for value in np.unique(both):  # average ranks of ties
        tied = both == value
        if tied.sum() > 1:
            ranks[tied] = ranks[tied].mean()
    r_imitator = ranks[len(expert):].sum()
    return float((r_imitator - len(imitator) * (len(imitator) + 1) / 2) / (len(expert) * len(imitator)))


def rollouts(policy, episodes: int, seed: int) -> tuple[np.ndarray, list[float], np.ndarray]:
    """The policy's transitions (s, s') over ``episodes`` seeded episodes, their returns, and
    the task's reward of each transition."""
    env = gym.make(ENV_ID)
    pairs, returns, rewards = [], [], []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed * 1000 + i)
        done, total = False, 0.0
        while not done:
            next_obs, reward, terminated, truncated, _ = env.step(policy(obs))
            pairs.append(np.concatenate([obs, next_obs]))
            rewards.append(float(reward))
            total += float(reward)
            obs, done = next_obs, terminated or truncated
        returns.append(total)
    return np.asarray(pairs, np.float32), returns, np.asarray(rewards)


def stochastic(optimizer, seed: int):
    """The training policy: actions drawn from the Gaussian, as the sampler draws them (clipped to the bounds)."""
    generator = torch.Generator().manual_seed(seed)

    @torch.no_grad()
    def act(obs: np.ndarray) -> np.ndarray:
        action = optimizer.policy.sample(torch.as_tensor(obs, dtype=torch.float32)[None], generator)[0]
        return np.clip(action.numpy(), -1.0, 1.0)
    return act


def learned_reward_ranking(model, pairs: np.ndarray, task_rewards: np.ndarray) -> tuple[float, float]:
    """Mean D on the pairs, and the Spearman correlation of -log D with the task's reward over them."""
    with torch.no_grad():
        logits = model.logits(torch.as_tensor(pairs))
    learned = adversarial.reward_of_logits(logits).numpy()
    rho = pd.Series(learned).rank().corr(pd.Series(task_rewards).rank())  # Spearman's: Pearson's of the ranks
    return float(torch.sigmoid(logits).mean()), float(rho)


def instances_of(cls: type) -> list:
    """A list that every ``cls`` made from now on joins (the agent's learned parts, which it does not return)."""
    made: list = []
    original_init = cls.__init__

    def init_and_keep(self, *args, **kwargs):
        original_init(self, *args, **kwargs)
        made.append(self)

    cls.__init__ = init_and_keep  # type: ignore[method-assign]
    return made


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seed", type=int, required=True, choices=[100, 101, 102, 103, 104])
    parser.add_argument("--label", required=True,
                        help="the setting's name in the output file: 2.0 for 2.0's settings, d5 for the shipped ones")
    parser.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                        help="a config option over the task's shipped file (repeatable; a TOML value, as tune.py's)")
    args = parser.parse_args()
    options = command_line_options(args.set)
    kept, optimizers = instances_of(adversarial.AdversarialReward), instances_of(policy_optimization.PolicyOptimizer)
    budget = PROTOCOLS["quick"].budget(ENV_ID)
    context = TrainContext(env_id=ENV_ID, demos=load_demos(ENV_ID, n_demos=10), seed=args.seed, budget=budget,
                           logger=logging.getLogger("plateau"))
    torch.manual_seed(args.seed)
    with overridden(options):
        policy = adversarial.GAIfO().train(context)
    (reward,) = kept
    (optimizer,) = optimizers
    imitator, returns, task_rewards = rollouts(policy, 10, args.seed)
    noisy, noisy_returns, noisy_task_rewards = rollouts(stochastic(optimizer, args.seed), 10, args.seed)
    expert = np.concatenate([np.hstack([d.observations[:-1], d.observations[1:]]) for d in context.demos])
    expert = expert.astype(np.float32)
    n = len(FEATURES)
    names = [*FEATURES, *(f"d_{f}" for f in FEATURES)]

    def view(pairs: np.ndarray) -> np.ndarray:
        return np.hstack([pairs[:, :n], pairs[:, n:] - pairs[:, :n]])

    e, i, i_noisy = view(expert), view(imitator), view(noisy)
    model = reward.model
    inputs = torch.as_tensor(imitator).requires_grad_(True)
    model.logits(inputs).sum().backward()
    grad = inputs.grad.numpy()
    # the gradient in (s, s') coordinates, per feature of s and of s' (the pair's 10 inputs)
    spread = np.concatenate([expert, imitator]).std(0)
    saliency = np.abs(grad).mean(0) * spread
    with torch.no_grad():
        d_expert = float(torch.sigmoid(model.logits(torch.as_tensor(expert))).mean())
    rows = [{"feature": name, "auc": auc(e[:, k], i[:, k]), "expert_mean": float(e[:, k].mean()),
             "imitator_mean": float(i[:, k].mean()), "expert_std": float(e[:, k].std()),
             "imitator_std": float(i[:, k].std()), "stochastic_auc": auc(e[:, k], i_noisy[:, k]),
             "stochastic_imitator_mean": float(i_noisy[:, k].mean()),
             "stochastic_imitator_std": float(i_noisy[:, k].std())} for k, name in enumerate(names)]
    for k in range(n):
        rows[k]["d_saliency_s"] = float(saliency[k])
        rows[k]["d_saliency_s_next"] = float(saliency[n + k])
    upright = {"expert": float((expert[:, 2] > 0.95).mean()), "imitator": float((imitator[:, 2] > 0.95).mean()),
               "stochastic_imitator": float((noisy[:, 2] > 0.95).mean())}
    score = normalized_score(ENV_ID, float(np.mean(returns)))
    d_imitator, rho = learned_reward_ranking(model, imitator, task_rewards)
    d_noisy, rho_noisy = learned_reward_ranking(model, noisy, noisy_task_rewards)
    policy_std = float(optimizer.policy.log_std.detach().exp().mean())
    stochastic_result = {"score": normalized_score(ENV_ID, float(np.mean(noisy_returns))), "returns": noisy_returns,
                         "d_imitator": d_noisy, "learned_reward_spearman": rho_noisy, "policy_std": policy_std}
    result = {"seed": args.seed, "label": args.label, "options": options, "score": score, "returns": returns,
              "d_expert": d_expert, "d_imitator": d_imitator, "learned_reward_spearman": rho,
              "upright_fraction": upright, "features": rows, "stochastic_policy": stochastic_result,
              "ifo_bench": ifo_bench.__version__}
    OUT.mkdir(exist_ok=True)
    path = OUT / f"swingup-plateau-{args.label}-seed{args.seed}.json"
    path.write_text(json.dumps(result, indent=2) + "\n")
    print(f"seed {args.seed} ({args.label}): score {score:.2f}; D on expert {d_expert:.2f}, on imitator "
          f"{d_imitator:.2f}; upright (cos > 0.95) expert {upright['expert']:.2f}, imitator {upright['imitator']:.2f}; "
          f"-log D ranks the imitator's steps as the task's reward does: Spearman {rho:.2f}")
    print(f"the stochastic training policy (std {policy_std:.2f}): score {stochastic_result['score']:.2f}, D on it "
          f"{d_noisy:.2f}, upright {upright['stochastic_imitator']:.2f}, Spearman {rho_noisy:.2f}")
    print("| feature | AUC | expert mean ± std | imitator mean ± std | D saliency (s / s') | stochastic policy: AUC, "
          "mean ± std |")
    print("|---|---:|---|---|---|---|")
    for r in sorted(rows, key=lambda r: -abs(r["auc"] - 0.5)):
        sal = f"{r['d_saliency_s']:.2f} / {r['d_saliency_s_next']:.2f}" if "d_saliency_s" in r else ""
        print(f"| {r['feature']} | {r['auc']:.2f} | {r['expert_mean']:+.3f} ± {r['expert_std']:.3f} | "
              f"{r['imitator_mean']:+.3f} ± {r['imitator_std']:.3f} | {sal} | {r['stochastic_auc']:.2f}, "
              f"{r['stochastic_imitator_mean']:+.3f} ± {r['stochastic_imitator_std']:.3f} |")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
