"""Can BCO's inverse model read the action from a pixel task's frames? A supervised probe.

BCO's inverse-dynamics model (``ifo_bench_agents.bco``: the paper's policy CNN on the frames
t-3 .. t+1, the same ``Regressor``, learning rate and batch as ``[pixels.bco]``) is fitted to
the uniform random actions of ``--steps`` transitions, as BCO's exploration collects them, and
scored on held-out transitions after each epoch, next to two controls: the same model on the
low-dim states of the same kind of transitions (what BCO's low-dim rows learn from), and a
ridge regression on the frames' second difference (frame t+1 - 2 frame t + frame t-1, where an
action's push first shows); and how many pixels one step's action moves at all (+1 against -1
from the same states). A mean squared error at the actions' variance (1/3 for uniform
actions on [-1, 1]) is a model that predicts the same action for every transition.

A diagnostic for issue 25's part (b) (BCO from pixels at -0.03 on the swing-up), not a protocol
run: tuning-seed episodes, nothing written but the printed table::

    python scripts/inverse_probe.py --task InvertedPendulumSwingup
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np
import torch

import ifo_bench
from ifo_bench.protocol import TUNING_SEEDS
from ifo_bench_agents.bco import BCOConfig, _Experience, _explore, transition_inputs  # BCO's own exploration
from ifo_bench_agents.config import section, task_config
from ifo_bench_agents.supervised import Regressor
from ifo_bench_agents.timing import PhaseTimer


def explore(env_id: str, steps: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``steps`` transitions under uniform random actions, by BCO's own exploration: states,
    actions, next states."""
    env = gym.make(env_id)
    rng, act_dim, experience = np.random.default_rng(seed), env.action_space.shape[0], _Experience()
    _explore(env, lambda obs: rng.uniform(-1, 1, act_dim).astype(np.float32), steps, seed, experience, PhaseTimer())
    env.close()
    return experience.arrays()


def action_footprint(env_id: str, seed: int, starts: int = 5, warm_up: int = 20) -> list[tuple[int, int]]:
    """From each of ``starts`` states (``warm_up`` uniform steps after a reset), one step of
    action +1 and one of -1: how many pixels of the next newest frame differ, and by how much
    at most (of 255)."""
    footprints = []
    for start in range(starts):
        newest = []
        for push in (1.0, -1.0):
            env = gym.make(env_id)
            rng = np.random.default_rng(seed + start)
            env.reset(seed=seed + start)
            for _ in range(warm_up):
                env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
            frames, *_ = env.step(np.full(env.action_space.shape, push, np.float32))
            newest.append(frames[-1].astype(int))
            env.close()
        difference = np.abs(newest[0] - newest[1])
        footprints.append((int((difference > 0).sum()), int(difference.max())))
    return footprints


def held_out_errors(task: str, obs_type: str, transitions: tuple[np.ndarray, ...], epochs: int,
                    seed: int) -> tuple[list[float], float]:
    """BCO's inverse model fitted to the first 80% of ``transitions`` (of the task's
    ``obs_type`` variant): its held-out mean squared error after each epoch, and the held-out
    actions' variance."""
    cfg = section(task_config(task, obs_type), "bco", BCOConfig)
    states, actions, next_states = transitions
    x = transition_inputs(states, next_states)
    split = int(0.8 * len(x))
    torch.manual_seed(seed)
    model = Regressor(x.shape[1:], actions.shape[1], cfg.hidden, cfg.activation)
    model.set_input_statistics(x[:split])
    generator = torch.Generator().manual_seed(seed)
    errors = []
    for _ in range(epochs):
        model.fit(x[:split], actions[:split], 1, cfg.batch_size, cfg.learning_rate, generator)
        errors.append(float(((model.predict(x[split:]) - actions[split:]) ** 2).mean()))
    return errors, float(actions[split:].var())


def second_difference_ridge(transitions: tuple[np.ndarray, ...], penalties: tuple[float, ...]) -> dict[float, float]:
    """Held-out mean squared error of a ridge regression from the frames' second difference
    (frame t+1 - 2 frame t + frame t-1) to the action, per ridge penalty."""
    states, actions, next_states = transitions
    before, now, after = (f.astype(np.float32) / 255.0 for f in (states[:, -2], states[:, -1], next_states[:, -1]))
    x = (after - 2 * now + before).reshape(len(states), -1)
    split = int(0.8 * len(x))
    errors = {}
    for penalty in penalties:
        weights = np.linalg.solve(x[:split].T @ x[:split] + penalty * np.eye(x.shape[1]), x[:split].T @ actions[:split])
        errors[penalty] = float(((x[split:] @ weights - actions[split:]) ** 2).mean())
    return errors


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--task", required=True, choices=list(ifo_bench.TASKS))
    parser.add_argument("--steps", type=int, default=10_000, help="uniform transitions (80%% fitted, 20%% held out)")
    parser.add_argument("--epochs", type=int, default=6)
    parser.add_argument("--seed", type=int, default=TUNING_SEEDS[0], choices=TUNING_SEEDS)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    for obs_type in ("pixels", "state"):
        transitions = explore(ifo_bench.get_env_id(args.task, obs_type), args.steps, args.seed)
        errors, variance = held_out_errors(args.task, obs_type, transitions, args.epochs, args.seed)
        print(f"{args.task} {obs_type:6s} inverse model, held-out MSE per epoch: "
              f"{' '.join(f'{e:.4f}' for e in errors)} (the actions' variance {variance:.4f})")
        if obs_type == "pixels":
            footprint = action_footprint(ifo_bench.get_env_id(args.task, obs_type), args.seed)
            print(f"{args.task} pixels one step of +1 against -1, pixels of the next frame that differ (most by): "
                  f"{' '.join(f'{n} ({m})' for n, m in footprint)}")
            ridge = second_difference_ridge(transitions, (0.1, 1.0, 10.0))
            print(f"{args.task} pixels ridge on the frames' second difference, held-out MSE by penalty: "
                  f"{' '.join(f'{p:g}: {e:.4f}' for p, e in ridge.items())}")


if __name__ == "__main__":
    main()
