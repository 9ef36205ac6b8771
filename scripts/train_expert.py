"""Train the frozen expert of an ifo-bench task with TQC (sb3-contrib), resumably.

    pip install -e ".[train]"
    python scripts/train_expert.py --task Hopper            # trains, or resumes where it stopped
    python scripts/train_expert.py --task Hopper --status   # how far it is

Hyperparameters are in ``scripts/expert_config.json`` (rl-baselines3-zoo's, see there).
Every ``--checkpoint-every`` steps the model, the replay buffer (local only, large) and a
progress record are written atomically to ``runs/experts/<task>/``; the model files and the
evaluation log (``eval_log.csv``: 10 deterministic episodes per checkpoint) are small
enough to commit. Killed at any point, the next run resumes from the last checkpoint; if
the replay buffer is missing (e.g. a fresh clone), it resumes with an empty buffer and
re-collects ``learning_starts`` steps before updating again.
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
EVAL_SEED_BASE = 900_000  # seeds for checkpoint evaluations, apart from every protocol seed


def linear_schedule(start: float):
    return lambda progress_remaining: progress_remaining * start


def make_model(task: str, cfg: dict, env: gym.Env):
    from sb3_contrib import TQC

    kwargs = {k: v for k, v in cfg.items() if k not in ("algo", "n_timesteps")}
    lr = kwargs.pop("learning_rate")
    kwargs["learning_rate"] = linear_schedule(float(lr[4:])) if isinstance(lr, str) else lr
    top_drop = kwargs.pop("top_quantiles_to_drop_per_net", None)
    if top_drop is not None:
        kwargs["top_quantiles_to_drop_per_net"] = top_drop
    return TQC("MlpPolicy", env, seed=TRAIN_SEED, verbose=0, device="cpu", **kwargs)


def evaluate(model, task: str, episodes: int, seed: int) -> tuple[float, float]:
    env = gym.make(ifo_bench.env_id(task))
    returns = []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed + i)
        done, total = False, 0.0
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(action)
            total += reward
            done = terminated or truncated
        returns.append(total)
    env.close()
    return float(np.mean(returns)), float(np.std(returns))


def atomic_write_text(path: Path, text: str) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def train(task: str, run_dir: Path, checkpoint_every: int, eval_episodes: int) -> None:
    from stable_baselines3.common.monitor import Monitor

    cfg = json.loads(CONFIG_PATH.read_text())[task]
    run_dir.mkdir(parents=True, exist_ok=True)
    progress_path = run_dir / "progress.json"
    model_path, buffer_path = run_dir / "model.zip", run_dir / "replay_buffer.pkl"
    env = Monitor(gym.make(ifo_bench.env_id(task)))
    env.reset(seed=TRAIN_SEED)
    progress = json.loads(progress_path.read_text()) if progress_path.exists() else {"timesteps": 0}
    if progress["timesteps"] and model_path.exists():
        from sb3_contrib import TQC

        model = TQC.load(model_path, env=env, device="cpu")
        if buffer_path.exists():
            model.load_replay_buffer(buffer_path)
        else:  # warm restart: refill the buffer before updating again
            model.learning_starts = model.num_timesteps + cfg["learning_starts"]
        print(f"resumed {task} at {model.num_timesteps} steps (buffer {'kept' if buffer_path.exists() else 'empty'})")
    else:
        model = make_model(task, cfg, env)
    log_path = run_dir / "eval_log.csv"
    while model.num_timesteps < cfg["n_timesteps"]:
        start = time.time()
        chunk = min(checkpoint_every, cfg["n_timesteps"] - model.num_timesteps)
        model.learn(chunk, reset_num_timesteps=False, progress_bar=False)
        # Evaluate with seeds of this checkpoint, then write all checkpoint files.
        mean, std = evaluate(model, task, eval_episodes, EVAL_SEED_BASE + model.num_timesteps)
        tmp_model = run_dir / "model.tmp.zip"
        model.save(tmp_model)
        os.replace(tmp_model, model_path)
        model.save_replay_buffer(run_dir / "replay_buffer.tmp.pkl")
        os.replace(run_dir / "replay_buffer.tmp.pkl", buffer_path)
        new_log = not log_path.exists()
        with log_path.open("a", newline="") as f:
            writer = csv.writer(f)
            if new_log:
                writer.writerow(["timesteps", "eval_mean", "eval_std", "episodes", "wall_s"])
            writer.writerow([model.num_timesteps, f"{mean:.2f}", f"{std:.2f}", eval_episodes, f"{time.time() - start:.0f}"])
        if mean >= progress.get("best_eval_mean", -np.inf):
            tmp_best = run_dir / "best_model.tmp.zip"
            model.save(tmp_best)
            os.replace(tmp_best, run_dir / "best_model.zip")
            progress["best_eval_mean"], progress["best_timesteps"] = mean, model.num_timesteps
        progress["timesteps"] = model.num_timesteps
        atomic_write_text(progress_path, json.dumps(progress, indent=2))
        print(f"{task}: {model.num_timesteps} steps, eval {mean:.1f} ± {std:.1f}", flush=True)
    progress["done"] = True
    atomic_write_text(progress_path, json.dumps(progress, indent=2))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", required=True, choices=list(ifo_bench.TASKS), nargs="+")
    parser.add_argument("--run-dir", type=Path, default=Path("runs/experts"))
    parser.add_argument("--checkpoint-every", type=int, default=25_000)
    parser.add_argument("--eval-episodes", type=int, default=10)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--status", action="store_true", help="print progress and exit")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    for task in args.task:
        if args.status:
            path = args.run_dir / task / "progress.json"
            print(task, path.read_text() if path.exists() else "not started")
            continue
        train(task, args.run_dir / task, args.checkpoint_every, args.eval_episodes)


if __name__ == "__main__":
    main()
