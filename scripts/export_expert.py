"""Freeze a trained expert: turn the best PPO checkpoint into ifo_bench/data/experts/<task>.pt.

    python scripts/export_expert.py --task Hopper [--config Hopper-ppo-2M --seed 1] \\
        [--run-dir scripts/expert_runs] [--checkpoint best]

The .pt file holds plain tensors and numbers (loadable with ``torch.load(weights_only=True)``,
no stable-baselines3 needed): observation-normalization mean and variance, clip range, the
policy MLP's layer sizes, activation and weights. The export is checked: on 2,000
observations from the task, the exported policy's actions must equal stable-baselines3's
deterministic ``predict`` to 1e-6.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

import ifo_bench
from ifo_bench.experts import EXPERT_DIR, load_expert

sys.path.insert(0, str(Path(__file__).parent))
from train_expert import TRAIN_SEED, algorithm, load_config, require_checkpoint, run_name  # noqa: E402  (the script beside this one)


def _policy_layers(model) -> tuple[list[torch.nn.Linear], str]:
    """The linear layers of a PPO, TD3 or ARS policy, input to output, and its activation."""
    if hasattr(model.policy, "actor"):  # TD3: Linear/ReLU ... Linear, Tanh
        hidden = model.policy.actor.mu
        linears = [m for m in hidden if isinstance(m, torch.nn.Linear)]
        hidden = list(hidden)[:-1]  # the output tanh is not a hidden activation
    elif hasattr(model.policy, "mlp_extractor"):  # PPO: hidden layers, then the action head
        hidden = model.policy.mlp_extractor.policy_net
        linears = [m for m in hidden if isinstance(m, torch.nn.Linear)] + [model.policy.action_net]
    else:  # ARS: one Sequential, linear for the LinearPolicy
        hidden = model.policy.action_net
        linears = [m for m in hidden if isinstance(m, torch.nn.Linear)]
    activations = [type(m) for m in hidden if not isinstance(m, torch.nn.Linear)]
    names = {torch.nn.ReLU: "relu", torch.nn.Tanh: "tanh"}
    return linears, names[activations[0]] if activations else "relu"


def export(task: str, config: str, seed: int, run_dir: Path, checkpoint: str) -> Path:
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    prefix = "best_" if checkpoint == "best" else ""
    run_dir = run_dir / run_name(config, seed)
    require_checkpoint(run_dir, prefix)
    model = algorithm(load_config(config, task, seed)).load(run_dir / f"{prefix}model.zip", device="cpu")
    env_id = ifo_bench.get_env_id(task)
    norm = VecNormalize.load(str(run_dir / f"{prefix}vecnormalize.pkl"), DummyVecEnv([lambda: gym.make(env_id)]))
    if norm.norm_obs:
        obs_mean, obs_var, clip_obs = norm.obs_rms.mean, norm.obs_rms.var, float(norm.clip_obs)
    else:  # the identity: mean 0, var 1 - epsilon, no clipping
        dim = norm.observation_space.shape[0]
        obs_mean, obs_var, clip_obs = np.zeros(dim), np.full(dim, 1.0 - norm.epsilon), float("inf")
    linears, activation = _policy_layers(model)
    layers, index = {}, 0
    for i, linear in enumerate(linears):
        layers[f"{index}.weight"] = linear.weight.detach().clone()
        # ARS's linear policy has no bias: an all-zero one is the same function.
        bias = linear.bias if linear.bias is not None else torch.zeros(linear.out_features)
        layers[f"{index}.bias"] = bias.detach().clone()
        index += 2 if i < len(linears) - 1 else 1
    progress = json.loads((run_dir / "progress.json").read_text())
    blob = {
        "format_version": 1,
        "task": task,
        "obs_mean": torch.as_tensor(obs_mean, dtype=torch.float64),
        "obs_var": torch.as_tensor(obs_var, dtype=torch.float64),
        "clip_obs": clip_obs,
        "epsilon": float(norm.epsilon),
        "sizes": [linears[0].in_features] + [lin.out_features for lin in linears],
        "activation": activation,
        "output_activation": "tanh" if hasattr(model.policy, "actor") else None,
        "layers": layers,
        "trained_with": {
            "PPO": "PPO (stable-baselines3)",
            "TD3": "TD3 (stable-baselines3)",
            "ARS": "ARS (sb3-contrib)",
        }[type(model).__name__]
        + f", scripts/train_expert.py, scripts/expert_config.json entry {config!r}, seed {seed}",
        "checkpoint_timesteps": int(progress.get("best_timesteps" if checkpoint == "best" else "timesteps", -1)),
    }
    path = EXPERT_DIR / f"{task}.pt"
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save(blob, path)

    # Check the export against stable-baselines3 on observations the expert itself visits.
    expert, env = load_expert(env_id, verify=False), gym.make(env_id)  # no manifest names it yet
    obs, _ = env.reset(seed=123)
    worst = 0.0
    for _ in range(2000):
        ours = expert(obs)
        theirs, _ = model.predict(norm.normalize_obs(obs[None]).astype(np.float32), deterministic=True)
        worst = max(worst, float(np.abs(ours - np.clip(theirs[0], -1, 1)).max()))
        obs, _, terminated, truncated, _ = env.step(ours)
        if terminated or truncated:
            obs, _ = env.reset()
    if worst > 1e-6:
        raise SystemExit(f"export of {task} differs from stable-baselines3 by {worst}")
    print(f"{task}: exported {path} (max action difference to sb3: {worst:.2e})")
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", nargs="+", required=True, choices=list(ifo_bench.TASKS))
    parser.add_argument("--config", help="entry of expert_config.json (default: the task's name)")
    parser.add_argument("--seed", type=int, default=TRAIN_SEED, help="the run's training seed (default: %(default)s)")
    parser.add_argument("--run-dir", type=Path, default=Path("scripts/expert_runs"))
    parser.add_argument("--checkpoint", choices=["best", "last"], default="best")
    args = parser.parse_args()
    for task in args.task:
        export(task, args.config or task, args.seed, args.run_dir, args.checkpoint)


if __name__ == "__main__":
    main()
