"""Can the paper's policy trunk read a task's state from its frames? A supervised probe.

Frame stacks and the low-dim states behind them are recorded from the frozen expert with
Gaussian action noise (each episode's noise scale drawn from ``--noise``, so the states span
the expert's own and those of a failing policy); :class:`PolicyCNN` with a linear head is
then fitted to the standardized states and scored on held-out episodes. A state feature that
the trunk cannot read (held-out R^2 near 0) is one that no pixel policy with this trunk can
act on, whatever the RL settings. ``--frame-size`` asks whether resolution is what hides it,
``--camera-distance``/``--follow``/``--markers`` whether the camera's framing is (diagnostic
views: they make another task than the registered one), and ``--state`` adds the control: the
low-dim state itself through an MLP, which separates what the frames lack from what the probe
lacks.

``--act``: can the trunk *act* on the frames? DAgger (Ross et al. 2011) with the expert as the
teacher: the trunk with a linear action head is fitted to the expert's actions on the
expert's frames, then each round runs the fitted policy, labels every frame it visits with
the expert's action and refits on all frames so far; the table gives each round's
normalized score. A policy taught this way that still cannot hold the task tells that the
frames (at this size, with 4 of them stacked) do not carry what the task needs, and no
reward-driven learner with this trunk will do better; one that does says the RL side is
what fails.

A diagnostic for issue 25's Deliver 5 (the pixel line that does not learn a task), not a
protocol run: tuning-seed episodes, nothing written but the printed table (and ``--json``)::

    python scripts/pixel_probe.py --task InvertedDoublePendulum --pixels-version 0 --frame-size 64 128
    python scripts/pixel_probe.py --task InvertedDoublePendulum --pixels-version 0 --act --rounds 10 --epochs 5
    python scripts/pixel_probe.py --task InvertedDoublePendulum --pixels-version 0 --act \
        --camera-distance 1.3 --follow --markers
    python scripts/pixel_probe.py --task InvertedDoublePendulum --act   # pixels-v1: the view that the line above found
    python scripts/pixel_probe.py --task InvertedDoublePendulum --act --state --frame-size   # the control only

(the double pendulum's diagnostics ran on its pixels-v0, the fixed camera; ``--pixels-version
0`` gives it now that pixels-v1, the following camera with the rail markers, is the current).

Outputs and what they showed: ``scripts/tuning_runs/pixel-probe/`` and agents/configs/README.md.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass, replace

import gymnasium as gym
import numpy as np
import torch
from torch import nn

import ifo_bench
from ifo_bench.envs.camera import SideCamera
from ifo_bench.envs.pendulum import add_rail_markers
from ifo_bench.experts import load_expert
from ifo_bench.protocol import TUNING_SEEDS
from ifo_bench.scoring import normalized_score
from ifo_bench_agents.networks import network_for
from ifo_bench_agents.vision import as_network_input


@dataclass(frozen=True)
class View:
    """What the learner sees: frames of ``frame_size`` from the task's camera, optionally moved
    (``distance``; ``follow``: centred on the cart, as the walkers' camera follows the torso), or
    the low-dim state itself (``state``, through an MLP: the control that separates what the
    frames lack from what the probe or DAgger lacks). Camera changes are diagnostics only:
    they make a different task from the registered one."""

    frame_size: int = 64
    distance: float | None = None
    follow: bool = False
    state: bool = False
    markers: bool = False  # posts of distinct heights under the rail, so a following view still shows x
    version: int | None = None  # of the task's pixel id (None: the current; the double pendulum's v0: the fixed camera)

    def __str__(self) -> str:
        if self.state:
            return "low-dim state"
        camera = f", camera at {self.distance} m" if self.distance else ""
        version = "" if self.version is None else f"pixels-v{self.version}, "
        return (f"{version}{self.frame_size}px{camera}{', following the cart' if self.follow else ''}"
                f"{', rail markers' if self.markers else ''}")


def make_env(task: str, view: View) -> gym.Env:
    """The task's pixel env (``view.version`` of its pixel id, default the current one) as
    ``view`` sees it (the low-dim state is in ``info['state']`` either way)."""
    env_id = ifo_bench.get_env_id(task, "pixels")
    if view.version is not None:
        env_id = f"IfO/{task}-pixels-v{view.version}"
    env = gym.make(env_id, frame_size=view.frame_size)
    inner = env.unwrapped
    registered: SideCamera = inner.camera
    if view.distance is not None or view.follow:  # on the instance: the class's camera, the task's, stays
        inner.camera = replace(registered, distance=view.distance or registered.distance,
                               follow_x=view.follow or registered.follow_x)
    if view.follow and not registered.follow_x:  # the pendulums' camera centres on x = 0: centre it on the cart
        inner._prepare_render = inner._cart_x
    if view.markers:
        load_props = inner._load_image_props  # called once, when the scene is first loaded
        inner._load_image_props = lambda: (load_props(), add_rail_markers(inner._p))
    return env


def learner_network(input_shape: tuple[int, ...], outputs: int) -> nn.Module:
    """The agents' network: the paper's policy trunk and a linear head on frames, a 100-100 tanh
    MLP on a low-dim input."""
    return network_for(input_shape, outputs, hidden=[100, 100], activation="tanh")


def learner_input(view: View, obs: np.ndarray, info: dict) -> np.ndarray:
    return info["state"].astype(np.float32) if view.state else obs


@dataclass
class Recording:
    frames: np.ndarray  # (N, stack, size, size) uint8, or (N, state_dim) float32 for the low-dim view
    states: np.ndarray  # (N, state_dim) float32, the low-dim observation at the same step
    episode: np.ndarray  # (N,) episode index, for the held-out split
    clean: np.ndarray  # (N,) whether the step is from a noise-free (the expert's own) episode

    @property
    def expert_state_std(self) -> np.ndarray:
        """Per-feature std over the expert's own steps: the spread a controller must resolve."""
        return self.states[self.clean].std(0) if self.clean.any() else np.full(self.states.shape[1], np.nan)


def record(task: str, view: View, episodes: int, noise: list[float], seed: int, max_steps: int) -> Recording:
    """Noisy-expert episodes of the pixel task; the same seed gives the same states in any view."""
    env = make_env(task, view)
    expert = load_expert(ifo_bench.get_env_id(task))
    rng = np.random.default_rng(seed)
    frames, states, index, clean = [], [], [], []
    for episode in range(episodes):
        scale = noise[episode % len(noise)]
        obs, info = env.reset(seed=seed * 1000 + episode)
        for _ in range(max_steps):
            frames.append(learner_input(view, obs, info))
            states.append(info["state"].astype(np.float32))
            index.append(episode)
            clean.append(scale == 0.0)
            action = expert(info["state"]) + scale * rng.standard_normal(env.action_space.shape)
            obs, _, terminated, truncated, info = env.step(np.clip(action, -1, 1).astype(np.float32))
            if terminated or truncated:
                break
    env.close()
    return Recording(np.stack(frames), np.stack(states), np.asarray(index), np.asarray(clean))


def fit(model: nn.Module, frames: torch.Tensor, targets: torch.Tensor, epochs: int, rng: np.random.Generator,
        optimizer: torch.optim.Optimizer) -> float:
    """Minibatch regression of ``model(frames)`` on ``targets``; returns the last epoch's mean loss."""
    losses = []
    for _ in range(epochs):
        losses = []
        for batch in np.array_split(rng.permutation(len(frames)), max(1, len(frames) // 64)):
            loss = ((model(frames[batch]) - targets[batch]) ** 2).mean()
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            losses.append(loss.item())
    return float(np.mean(losses))


def fit_probe(data: Recording, epochs: int, seed: int, held_out: float = 0.25) -> dict[str, np.ndarray]:
    """Fit trunk + linear head on the first episodes, score on the last ``held_out`` of them.

    Returns the held-out R^2 per feature, and the RMSE (in the state's units) over all
    held-out frames and over the held-out noise-free (expert) frames alone.
    """
    torch.manual_seed(seed)
    n_episodes = int(data.episode.max()) + 1
    test = data.episode >= n_episodes - max(1, round(held_out * n_episodes))  # whole episodes, every noise scale
    train = ~test
    mean, std = data.states[train].mean(0), data.states[train].std(0) + 1e-6
    targets = torch.as_tensor((data.states - mean) / std)
    model = learner_network(data.frames.shape[1:], data.states.shape[1])
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-3)
    frames = as_network_input(data.frames)
    train_index = np.flatnonzero(train)
    fit(model, frames[train_index], targets[train_index], epochs, np.random.default_rng(seed), optimizer)
    test_index = np.flatnonzero(test)
    with torch.no_grad():
        predicted = torch.cat([model(frames[chunk]) for chunk in np.array_split(test_index, 16)]).numpy()
    error = (predicted - targets[test_index].numpy()) * std  # in the state's own units
    truth = data.states[test_index]
    expert = data.clean[test_index]
    return {"r2": 1 - (error ** 2).mean(0) / truth.var(0).clip(1e-12),
            "rmse": np.sqrt((error ** 2).mean(0)),
            "rmse_expert": np.sqrt((error[expert] ** 2).mean(0)) if expert.any() else np.full(error.shape[1], np.nan),
            "n_train": np.asarray(train.sum()), "n_test": np.asarray(test.sum())}


def dagger(task: str, view: View, rounds: int, episodes: int, epochs: int, seed: int,
           teacher_noise: float = 0.1) -> list[dict[str, float]]:
    """DAgger from the expert on the pixel task; one row per round (round 0: the expert's own frames)."""
    torch.manual_seed(seed)
    env_id = ifo_bench.get_env_id(task, "pixels")
    env = make_env(task, view)
    expert = load_expert(ifo_bench.get_env_id(task))
    act_dim = env.action_space.shape[0]
    shape = (env.unwrapped.state_dim,) if view.state else env.observation_space.shape
    policy = learner_network(shape, act_dim)
    optimizer = torch.optim.Adam(policy.parameters(), lr=1e-3)
    rng = np.random.default_rng(seed)
    frames: list[np.ndarray] = []
    labels: list[np.ndarray] = []
    rows = []
    for round_ in range(rounds + 1):
        start = time.perf_counter()
        returns, lengths = [], []
        for episode in range(episodes):
            obs, info = env.reset(seed=seed * 1000 + round_ * episodes + episode)
            total, steps, done = 0.0, 0, False
            while not done:
                teacher = expert(info["state"])
                frames.append(learner_input(view, obs, info))
                labels.append(teacher)
                if round_ == 0:  # the teacher acts, a little noisy so that its frames cover more than one path
                    action = teacher + teacher_noise * rng.standard_normal(act_dim)
                else:
                    with torch.no_grad():
                        action = policy(as_network_input(frames[-1][None]))[0].numpy()
                obs, reward, terminated, truncated, info = env.step(np.clip(action, -1, 1).astype(np.float32))
                total, steps, done = total + float(reward), steps + 1, terminated or truncated
            returns.append(total)
            lengths.append(steps)
        loss = fit(policy, as_network_input(np.stack(frames)), torch.as_tensor(np.stack(labels)), epochs, rng,
                   optimizer)
        rows.append({"round": round_, "acting": "expert" if round_ == 0 else "policy",
                     "score": float(np.mean(normalized_score(env_id, returns))),
                     "mean_return": float(np.mean(returns)), "mean_length": float(np.mean(lengths)),
                     "frames": len(frames), "fit_loss": loss, "seconds": round(time.perf_counter() - start, 1)})
        print(f"  round {round_} ({rows[-1]['acting']} acting): score {rows[-1]['score']:.3f}, return "
              f"{rows[-1]['mean_return']:.0f}, length {rows[-1]['mean_length']:.0f}, {len(frames)} frames, "
              f"fit loss {loss:.4f}, {rows[-1]['seconds']} s", flush=True)
    env.close()
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--task", required=True, choices=list(ifo_bench.TASKS))
    parser.add_argument("--frame-size", type=int, nargs="*", default=[64],
                        help="frame sizes to view (none: only the --state control)")
    parser.add_argument("--episodes", type=int, default=40)
    parser.add_argument("--max-steps", type=int, default=400, help="steps kept per episode")
    parser.add_argument("--noise", type=float, nargs="+", default=[0.0, 0.2, 0.5, 1.0],
                        help="action-noise scales, one per episode in turn")
    parser.add_argument("--epochs", type=int, default=30)
    parser.add_argument("--seed", type=int, default=TUNING_SEEDS[0], choices=TUNING_SEEDS)
    parser.add_argument("--camera-distance", type=float, help="move the task's camera (a diagnostic view)")
    parser.add_argument("--follow", action="store_true", help="centre the camera on the cart (the pendulums)")
    parser.add_argument("--markers", action="store_true", help="posts under the rail (the pendulums), for --follow")
    parser.add_argument("--pixels-version", type=int, help="the version of the task's pixel id (default: the current; "
                        "the double pendulum's pixels-v0 is its fixed camera, where the outputs' diagnostics ran)")
    parser.add_argument("--state", action="store_true", help="add the low-dim state through an MLP, the control")
    parser.add_argument("--act", action="store_true", help="DAgger from the expert instead of the state probe")
    parser.add_argument("--rounds", type=int, default=6, help="--act: DAgger rounds after the expert's")
    parser.add_argument("--json", help="also write the table to this file")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)  # one core, like the agents' runs (the other is the campaign's)
    views = [View(size, args.camera_distance, args.follow, markers=args.markers, version=args.pixels_version)
             for size in args.frame_size]
    views += [View(state=True)] if args.state else []
    if args.act:
        results = {}
        for view in views:
            print(f"{args.task}, {view}: DAgger from the expert ({args.episodes} episodes a round)")
            results[str(view)] = dagger(args.task, view, args.rounds, args.episodes, args.epochs, args.seed)
        if args.json:
            with open(args.json, "w") as file:
                json.dump({"task": args.task, "args": vars(args), "dagger": results}, file, indent=1)
        return
    report = {}
    for view in views:
        start = time.perf_counter()
        data = record(args.task, view, args.episodes, args.noise, args.seed, args.max_steps)
        scores = fit_probe(data, args.epochs, args.seed)
        report[str(view)] = {"r2": scores["r2"].round(3).tolist(), "rmse": scores["rmse"].round(4).tolist(),
                             "rmse_expert": scores["rmse_expert"].round(4).tolist(),
                             "expert_std": data.expert_state_std.round(4).tolist(),
                             "samples": [int(scores["n_train"]), int(scores["n_test"])],
                             "seconds": round(time.perf_counter() - start, 1)}
    dims = len(next(iter(report.values()))["r2"])
    print(f"{args.task}: per state feature, held-out R^2 (RMSE on the expert's own frames / the expert's own std)")
    print("  views: " + " | ".join(report))
    for i in range(dims):
        cells = [f"{r['r2'][i]:6.3f} ({r['rmse_expert'][i]:.3g}/{r['expert_std'][i]:.3g})" for r in report.values()]
        print(f"  feature {i:2d}: " + "  ".join(cells))
    for name, r in report.items():
        print(f"  {name}: {r['samples'][0]} train / {r['samples'][1]} held-out frames, {r['seconds']} s")
    if args.json:
        with open(args.json, "w") as file:
            json.dump({"task": args.task, "args": vars(args), "report": report}, file, indent=1)


if __name__ == "__main__":
    main()
