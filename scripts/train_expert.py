"""Train the frozen expert of an ifo-bench task with PPO or TD3 (stable-baselines3) or ARS
(sb3-contrib, linear policy), resumably.

    pip install -e ".[train]"
    python scripts/train_expert.py --task Hopper            # trains, or resumes where it stopped
    python scripts/train_expert.py --task Hopper --status   # how far it is
    python scripts/train_expert.py --task Hopper --config Hopper-td3   # another config entry

    python scripts/train_expert.py --task Hopper --config Hopper-ppo-2M --seed 1   # another training seed

Hyperparameters are in ``scripts/expert_config.json`` (rl-baselines3-zoo's, see there).
``--seed`` (default 0) seeds the algorithm and the training envs. An entry with
``"init_from": {"run": "<run directory>"}`` is a second training stage: it starts from that
run's best checkpoint with its own hyperparameters and a fresh step count.
Every ``--checkpoint-every`` steps the model, the observation-normalization statistics and
a progress record are written atomically to ``<run-dir>/<task>/`` and the checkpoint is
evaluated (deterministic episodes, seeds apart from every protocol seed) into
``eval_log.csv``; the best checkpoint so far is kept as ``best_model.zip`` +
``best_vecnormalize.pkl``. A run killed at any point resumes from its last checkpoint, in
this session or a later one; TD3 also checkpoints its replay buffer (``replay_buffer.pkl``,
too big for git: a resume on another machine starts from an empty buffer).
The run directory is named after the config entry (``--config``, default: the task) and,
for a seed other than 0, the seed: ``<run-dir>/<config>-seed<N>/``.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

import ifo_bench

CONFIG_PATH = Path(__file__).with_name("expert_config.json")
TRAIN_SEED = 0
#: The last commit whose tree holds the shipped experts' SB3 checkpoints (best_model.zip,
#: best_vecnormalize.pkl); they left the tree after it (7 MB of training leftovers), not the history.
CHECKPOINTS_COMMIT = "e8962d4"
EVAL_SEED_BASE = 900_000  # checkpoint evaluations; far from the demo and protocol seeds


def require_checkpoint(run_dir: Path, prefix: str = "best_") -> None:
    """Refuse, saying how to get them back, when a run's checkpoint files are not here."""
    missing = [name for name in (f"{prefix}model.zip", f"{prefix}vecnormalize.pkl") if not (run_dir / name).exists()]
    if missing:
        raise SystemExit(f"no {' or '.join(missing)} in {run_dir}: train that run first, or, for a shipped "
                         "expert's lineage, restore them from the history: "
                         f"git restore --source {CHECKPOINTS_COMMIT} -- '{run_dir}/best_*'")


def _schedule(value):
    if isinstance(value, str) and value.startswith("lin_"):
        start = float(value[4:])
        return lambda progress_remaining: progress_remaining * start
    return value


def _algo_kwargs(cfg: dict) -> dict:
    skip = ("algo", "policy", "normalize_reward", "normalize_obs", "n_timesteps", "n_envs", "policy_kwargs",
            "eval_episodes", "action_noise_std", "task", "seed", "init_from")
    kwargs = {k: _schedule(v) for k, v in cfg.items() if k not in skip and not k.startswith("_")}
    if "action_noise_std" in cfg:
        from stable_baselines3.common.noise import NormalActionNoise

        dim = gym.make(ifo_bench.get_env_id(cfg["task"])).action_space.shape[0]
        kwargs["action_noise"] = NormalActionNoise(np.zeros(dim), cfg["action_noise_std"] * np.ones(dim))
    policy_kwargs = dict(cfg.get("policy_kwargs", {}))
    if "activation_fn" in policy_kwargs:
        policy_kwargs["activation_fn"] = {"relu": torch.nn.ReLU, "tanh": torch.nn.Tanh}[policy_kwargs["activation_fn"]]
    if policy_kwargs:
        kwargs["policy_kwargs"] = policy_kwargs
    return kwargs


def algorithm(cfg: dict):
    """The stable-baselines3 class a task's config names (PPO by default)."""
    if cfg.get("algo", "ppo") == "ars":
        from sb3_contrib import ARS

        return ARS
    if cfg.get("algo") == "td3":
        from stable_baselines3 import TD3

        return TD3
    from stable_baselines3 import PPO

    return PPO


def evaluate(model, venv, task: str, episodes: int, seed: int) -> list[float]:
    """Deterministic returns of ``model`` with frozen observation normalization."""
    env = gym.make(ifo_bench.get_env_id(task))
    returns = []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed + i)
        done, total = False, 0.0
        while not done:
            action, _ = model.predict(venv.normalize_obs(obs).astype(np.float32), deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(action)
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    env.close()
    return returns


def _atomic(path: Path, write) -> None:
    """Write through ``write(tmp_path)`` then rename, so a kill never leaves half a file."""
    tmp = path.with_name(path.stem + ".tmp" + path.suffix)
    write(tmp)
    os.replace(tmp, path)


def _make_or_resume(task: str, cfg: dict, run_dir: Path, timesteps: int):
    """The model and its (normalizing) vector env, new or loaded from the last checkpoint."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    cls = algorithm(cfg)
    seed = cfg["seed"]
    venv = make_vec_env(ifo_bench.get_env_id(task), n_envs=cfg["n_envs"], seed=seed + timesteps)
    if timesteps and (run_dir / "model.zip").exists():
        venv = VecNormalize.load(str(run_dir / "vecnormalize.pkl"), venv)
        # Config changes to these apply to the resumed run (a new buffer_size to a new buffer).
        changed = {k: v for k, v in _algo_kwargs(cfg).items() if k in ("gamma", "action_noise", "buffer_size")}
        model = cls.load(run_dir / "model.zip", env=venv, device="cpu", **changed)
        if (run_dir / "replay_buffer.pkl").exists():
            model.load_replay_buffer(run_dir / "replay_buffer.pkl")
        elif hasattr(model, "replay_buffer"):
            # The buffer is git-ignored (144 MB), so a fresh clone resumes without it: refill
            # learning_starts steps before the first update, or the first updates would
            # resample a handful of transitions hundreds of times.
            model.learning_starts = model.num_timesteps + cfg.get("learning_starts", 0)
            print(f"no replay buffer in {run_dir}: warming up for {cfg.get('learning_starts', 0)} steps", flush=True)
        print(f"resumed {task} at {model.num_timesteps} steps", flush=True)
        return model, venv
    if "init_from" in cfg:
        return _fine_tune_start(cls, cfg, venv, run_dir.parent / cfg["init_from"]["run"], seed)
    venv = VecNormalize(venv, norm_obs=cfg.get("normalize_obs", True), norm_reward=cfg.get("normalize_reward", True))
    policy = cfg.get("policy", "MlpPolicy")
    return cls(policy, venv, seed=seed, device="cpu", verbose=0, **_algo_kwargs(cfg)), venv


def _fine_tune_start(cls, cfg: dict, venv, source: Path, seed: int):
    """A new run that starts from another run's best checkpoint (weights, optimizer state and
    normalization statistics) with this entry's hyperparameters and a fresh step count."""
    from stable_baselines3.common.vec_env import VecNormalize

    require_checkpoint(source)
    venv = VecNormalize.load(str(source / "best_vecnormalize.pkl"), venv)
    kwargs = {k: v for k, v in _algo_kwargs(cfg).items() if k != "policy_kwargs"}  # the architecture is the source's
    model = cls.load(source / "best_model.zip", env=venv, device="cpu", **kwargs)
    model.set_random_seed(seed)
    model.num_timesteps = 0
    print(f"fine-tuning from {source / 'best_model.zip'}", flush=True)
    return model, venv


def _save_checkpoint(model, venv, run_dir: Path, prefix: str = "") -> None:
    _atomic(run_dir / f"{prefix}model.zip", model.save)
    _atomic(run_dir / f"{prefix}vecnormalize.pkl", lambda p: venv.save(str(p)))
    if not prefix and getattr(model, "replay_buffer", None) is not None:
        _atomic(run_dir / "replay_buffer.pkl", model.save_replay_buffer)


def load_config(name: str, task: str, seed: int = TRAIN_SEED) -> dict:
    """The config entry ``name`` of ``expert_config.json`` (for ``task``, trained with ``seed``)."""
    configs = json.loads(CONFIG_PATH.read_text())
    if name not in configs:
        raise SystemExit(
            f"no config {name!r} in {CONFIG_PATH}; entries: {', '.join(k for k in configs if not k.startswith('_'))}"
        )
    return {**configs[name], "task": task, "seed": seed}


def run_name(config: str, seed: int) -> str:
    """The run directory's name: the config entry, and the seed unless it is the default."""
    return config if seed == TRAIN_SEED else f"{config}-seed{seed}"


def train(task: str, config: str, seed: int, run_dir: Path, checkpoint_every: int, eval_episodes: int) -> None:
    from stable_baselines3.common.callbacks import BaseCallback

    cfg = load_config(config, task, seed)
    eval_episodes = cfg.get("eval_episodes", eval_episodes)
    run_dir.mkdir(parents=True, exist_ok=True)
    progress_path = run_dir / "progress.json"
    progress = json.loads(progress_path.read_text()) if progress_path.exists() else {"timesteps": 0}
    model, venv = _make_or_resume(task, cfg, run_dir, progress["timesteps"])
    log_path = run_dir / "eval_log.csv"
    clock = {"start": time.time(), "next": (model.num_timesteps // checkpoint_every + 1) * checkpoint_every}

    def checkpoint() -> None:
        returns = evaluate(model, venv, task, eval_episodes, EVAL_SEED_BASE + model.num_timesteps)
        mean, std = float(np.mean(returns)), float(np.std(returns))
        _save_checkpoint(model, venv, run_dir)
        if mean >= progress.get("best_eval_mean", -np.inf):
            _save_checkpoint(model, venv, run_dir, prefix="best_")
            progress.update(best_eval_mean=mean, best_timesteps=model.num_timesteps)
        new_log = not log_path.exists()
        with log_path.open("a", newline="") as f:
            writer = csv.writer(f)
            if new_log:
                writer.writerow(["timesteps", "eval_mean", "eval_std", "episodes", "wall_s"])
            wall = f"{time.time() - clock['start']:.0f}"
            writer.writerow([model.num_timesteps, f"{mean:.2f}", f"{std:.2f}", eval_episodes, wall])
        progress["timesteps"] = model.num_timesteps
        _atomic(progress_path, lambda p: p.write_text(json.dumps(progress, indent=2)))
        print(f"{task}: {model.num_timesteps} steps, eval {mean:.1f} ± {std:.1f}", flush=True)
        clock["start"] = time.time()

    class Checkpoints(BaseCallback):
        """Checkpoint at the first rollout start past every ``checkpoint_every`` steps, when
        the model has been updated with every step collected so far."""

        def _on_step(self) -> bool:
            return True

        def _on_rollout_start(self) -> None:
            if self.model.num_timesteps >= clock["next"]:
                checkpoint()
                clock["next"] = (self.model.num_timesteps // checkpoint_every + 1) * checkpoint_every

    # One learn() call for the whole remaining budget: schedules (lin_...) then run over the
    # configured n_timesteps, also after a resume, as in rl-baselines3-zoo.
    remaining = cfg["n_timesteps"] - model.num_timesteps
    if remaining > 0:
        model.learn(remaining, reset_num_timesteps=False, callback=Checkpoints())
        checkpoint()  # the final model
    progress["done"] = True
    _atomic(progress_path, lambda p: p.write_text(json.dumps(progress, indent=2)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", required=True, choices=list(ifo_bench.TASKS), nargs="+")
    parser.add_argument("--config", help="entry of expert_config.json (default: the task's name)")
    parser.add_argument("--seed", type=int, default=TRAIN_SEED, help="training seed (default: %(default)s)")
    parser.add_argument("--run-dir", type=Path, default=Path("scripts/expert_runs"))
    parser.add_argument("--checkpoint-every", type=int, default=100_000)
    parser.add_argument("--eval-episodes", type=int, default=10)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--status", action="store_true", help="print progress and exit")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    for task in args.task:
        config = args.config or task
        if args.status:
            name = run_name(config, args.seed)
            path = args.run_dir / name / "progress.json"
            print(name, path.read_text() if path.exists() else "not started")
            continue
        train(task, config, args.seed, args.run_dir / run_name(config, args.seed), args.checkpoint_every,
              args.eval_episodes)


if __name__ == "__main__":
    main()
