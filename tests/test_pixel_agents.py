"""The reference agents on pixel tasks: the paper's networks (its Figure 2), one update of
each pixel agent, the pixel-RL reference line kept off the leaderboard, and (slow) that
pixel GAIfO learns on the swing-up."""

import logging

import numpy as np
import pytest
import torch

import ifo_bench
from ifo_bench.agent import TrainContext
from ifo_bench.protocol import PROTOCOLS
from ifo_bench_agents.adversarial import GAIL, Discriminator, DiscriminatorConfig, GAIfO, transition_features
from ifo_bench_agents.bco import BCO, BCOAlpha
from ifo_bench_agents.config import overridden, section, task_config
from ifo_bench_agents.networks import GaussianPolicy
from ifo_bench_agents.policy_optimization import PolicyOptimizer, RLConfig
from ifo_bench_agents.reinforcement import EnvRewardRL
from ifo_bench_agents.sampling import Batch
from ifo_bench_agents.tcn import TCN
from ifo_bench_agents.vision import PolicyCNN, TransitionCNN

PIXEL_ID = "IfO/InvertedPendulumSwingup-pixels-v0"
STACK = (4, 64, 64)


def _shapes_through(layers, x):
    shapes = []
    for layer in layers:
        x = layer(x)
        if isinstance(layer, (torch.nn.Conv2d, torch.nn.Linear)):
            shapes.append(tuple(x.shape[1:]))
    return shapes


def test_policy_cnn_is_the_papers():
    net = PolicyCNN(STACK)
    convs = [m for m in net.modules() if isinstance(m, torch.nn.Conv2d)]
    assert [(c.in_channels, c.out_channels, c.kernel_size, c.stride) for c in convs] == [
        (4, 8, (8, 8), (4, 4)), (8, 16, (4, 4), (2, 2))]
    assert _shapes_through(net.layers, torch.zeros(2, *STACK, dtype=torch.uint8)) == [(8, 15, 15), (16, 6, 6), (128,)]
    assert sum(isinstance(m, torch.nn.ReLU) for m in net.modules()) == 3


def test_discriminator_cnn_is_the_papers():
    net = TransitionCNN((3, 64, 64))
    convs = [m for m in net.modules() if isinstance(m, torch.nn.Conv2d)]
    assert [(c.in_channels, c.out_channels, c.kernel_size, c.stride) for c in convs] == [
        (3, 16, (5, 5), (2, 2)), (16, 32, (5, 5), (2, 2)), (32, 64, (5, 5), (2, 2))]
    assert _shapes_through(net.layers, torch.zeros(2, 3, 64, 64)) == [(16, 30, 30), (32, 13, 13), (64, 5, 5), (1,)]
    assert sum(isinstance(m, torch.nn.LeakyReLU) for m in net.modules()) == 3


def test_frames_stay_uint8_until_the_network_scales_them():
    frames = torch.full((1, *STACK), 255, dtype=torch.uint8)
    net = PolicyCNN(STACK)
    np.testing.assert_allclose(net(frames).detach(), net(torch.ones(1, *STACK)).detach())


def test_the_discriminator_sees_frames_t_minus_1_to_t_plus_1():
    # a stack holds frames (t-3 .. t); the next one (t-2 .. t+1): frame k is filled with k
    obs = np.stack([np.full(STACK, 0, np.uint8) + np.arange(4, dtype=np.uint8)[:, None, None]])
    next_obs = obs + 1
    assert transition_features(obs, next_obs)[0, :, 0, 0].tolist() == [2, 3, 4]
    assert Discriminator((3, 64, 64), _d_config()).logits(
        torch.as_tensor(transition_features(obs, next_obs))
    ).shape == (1,)


def _frame_batch(steps: int = 40, n_envs: int = 5, seed: int = 0) -> Batch:
    rng = np.random.default_rng(seed)
    frames = lambda: rng.integers(0, 256, (steps, n_envs, *STACK), dtype=np.uint8)  # noqa: E731
    return Batch(obs=frames(), actions=rng.normal(size=(steps, n_envs, 1)).astype(np.float32), next_obs=frames(),
                 env_rewards=np.zeros((steps, n_envs), np.float32), terminated=np.zeros((steps, n_envs), bool),
                 truncated=np.zeros((steps, n_envs), bool), timesteps=np.zeros((steps, n_envs), np.int64))


def test_a_trpo_step_scales_the_frames_once_and_passes_the_batch_once_per_candidate():
    # the update's cost on pixels is the policy CNN on the whole batch: one pass for the old
    # policy and the surrogate's gradient, one per line-search candidate, each on frames that
    # were scaled once before (not converted from uint8 again in every pass)
    batch = _frame_batch()
    config = section(task_config("InvertedPendulumSwingup", "pixels"), "rl", RLConfig)
    torch.manual_seed(0)
    optimizer = PolicyOptimizer(STACK, 1, config)
    full_batch_inputs = []
    optimizer.policy.mean_net.register_forward_pre_hook(
        lambda _, args: full_batch_inputs.append(args[0].dtype) if len(args[0]) == len(batch) else None)
    rewards = np.random.default_rng(1).normal(size=batch.env_rewards.shape).astype(np.float32)
    logs = optimizer.update(batch, rewards, torch.Generator().manual_seed(0))
    candidates = round(np.log2(1 / logs["step_fraction"])) + 1 if logs["step_fraction"] else config.line_search_steps
    assert len(full_batch_inputs) == 1 + candidates
    assert set(full_batch_inputs) == {torch.float32}


def test_a_pixel_policy_refuses_low_dim_normalization():
    with pytest.raises(ValueError, match="normalize_obs is for low-dim"):
        GaussianPolicy(STACK, 1, [8], "tanh", -0.5, normalize_obs=True)


def _d_config():
    return DiscriminatorConfig(hidden=[8], activation="tanh", learning_rate=1e-3, updates_per_iteration=1, batch_size=8)


def _context(budget: int, n_demos: int = 1, env_id: str = PIXEL_ID, expert_actions: bool = False,
             seed: int = 0) -> TrainContext:
    return TrainContext(env_id=env_id, demos=ifo_bench.load_demos(env_id, n_demos=n_demos), seed=seed, budget=budget,
                        logger=logging.getLogger("test"), expert_actions=expert_actions)


#: Small enough for one quick iteration of each agent (the networks are the paper's).
SMALL = {"rl": {"steps_per_iteration": 200, "n_envs": 2, "value_epochs": 1},
         "adversarial": {"updates_per_iteration": 2, "batch_size": 16},
         "tcn": {"training_steps": 3, "batch_size": 8},
         "bco": {"pre_demo_steps": 1000, "alpha": 0.2, "rounds": 1, "inverse_epochs": 1, "policy_epochs": 1,
                 "inverse_refit_epochs": 1, "policy_refit_epochs": 1}}


@pytest.mark.parametrize("agent_class, budget", [(GAIfO, 400), (TCN, 400), (EnvRewardRL, 400), (BCO, 1000),
                                                 (BCOAlpha, 1200)])
def test_one_update_of_each_pixel_agent_gives_a_policy_of_frames(agent_class, budget):
    context = _context(budget)
    with overridden(SMALL):
        policy = agent_class().train(context)
    env = ifo_bench.make(PIXEL_ID)
    obs, _ = env.reset(seed=0)
    action = policy(obs)
    env.close()
    assert obs.dtype == np.uint8 and obs.shape == STACK
    assert action.shape == (1,) and action.dtype == np.float32 and np.all(np.abs(action) <= 1)
    assert context.steps_used <= budget and context.progress, "the agent trained and recorded its curve"


def test_gail_is_not_run_on_pixels():
    with pytest.raises(ValueError, match="not run on pixel tasks"):
        GAIL().train(_context(400, expert_actions=True))


def test_the_pixel_rl_reference_line_is_refused_by_submit(tmp_path):
    from ifo_bench.record import submit
    from ifo_bench.results import ResultsError, read_results, write_results

    board = tmp_path / "leaderboard.csv"
    row = read_results(tmp_path / "none.csv").reindex([0])
    row.loc[0] = {
        "agent": "rl-env-reward", "agent_version": "2.0", "protocol": "pixels", "env_id": PIXEL_ID,
        "task": "InvertedPendulumSwingup", "obs_type": "pixels", "n_demos": 10, "seed": 0, "status": "ok",
        "error": "", "env_steps": 1000, "budget": 1_000_000, "wall_time_s": 1.0, "eval_episodes": 10,
        "mean_return": -934.9, "std_return": 0.0,
        "normalized_score": float(ifo_bench.normalized_score(PIXEL_ID, -934.9)), "uses_expert_actions": False,
        "ifo_bench_version": "0.1.0", "git_commit": "x", "date": "d", "machine": "m", "uses_env_reward": True,
    }
    results = tmp_path / "r.csv"
    write_results(results, row)
    with pytest.raises(ResultsError, match="learns from the task's own reward"):
        submit(results, board)
    assert not board.exists()


@pytest.mark.slow
def test_the_core_learns_the_swingup_from_pixels_on_its_true_reward():
    """The pixel reference line (the core and policy CNN on the task's reward), tuning seed
    100, the pixel swing-up's protocol budget (1M steps): measured at b2b99da -928 over the
    first three iterations, flat at -840 from 100k to 480k, then +142 over the last three
    (low-dim agents learn the swing-up within 60k). Within 300k steps it learns on some
    trajectories and not on others (the same seed before b2b99da's rounding-level changes
    took off at 200k, after them it stays flat to 480k), so the test gives it the budget the
    protocol does. About 30-40 minutes on one core."""
    context = _context(PROTOCOLS["pixels"].budget(PIXEL_ID), n_demos=1, seed=100)
    EnvRewardRL().train(context)
    returns = [p["train_return"] for p in context.progress if "train_return" in p]
    assert np.mean(returns[-3:]) > np.mean(returns[:3]) + 300


@pytest.mark.slow
def test_pixel_gaifo_learns_the_swingup():
    """GAIfO from pixels, tuning seed 100, the pixel swing-up's protocol budget (1M steps):
    measured at b2b99da -924 over the first three iterations, -692 at 300k, -385 at 450k,
    -207 at 700k and -156 over the last three (the reference line, the same seed: +142). At
    300k it had risen by only 244 (before b2b99da's rounding-level changes the same seed
    rose by 399 there), so the test gives it the budget the protocol does. About 45 minutes
    on one core."""
    context = _context(PROTOCOLS["pixels"].budget(PIXEL_ID), n_demos=10, seed=100)
    GAIfO().train(context)
    returns = [p["train_return"] for p in context.progress if "train_return" in p]
    assert np.mean(returns[-3:]) > np.mean(returns[:3]) + 300


def test_the_gradient_penalty_works_on_frames():
    from ifo_bench_agents.adversarial import discriminator_loss

    config = DiscriminatorConfig(hidden=[8], activation="tanh", learning_rate=1e-3, updates_per_iteration=1,
                                 batch_size=4, gradient_penalty=10.0)
    model = Discriminator((3, 64, 64), config)
    frames = torch.randint(0, 256, (4, 3, 64, 64), dtype=torch.uint8)
    penalized, _ = discriminator_loss(model, frames, frames, config)
    plain, _ = discriminator_loss(
        model, frames, frames, DiscriminatorConfig(**{**config.__dict__, "gradient_penalty": 0.0})
    )
    assert float(penalized.detach()) > float(plain.detach())
    # the penalty is the squared norm of each input's whole gradient (all frames and pixels)
    inputs = (frames.float() / 255).requires_grad_()
    (grad,) = torch.autograd.grad(model.logits(inputs).sum(), inputs)
    expected = 10.0 * float(grad.pow(2).sum()) / len(frames)
    assert float(penalized.detach() - plain.detach()) == pytest.approx(expected, rel=1e-4)


def test_the_pixels_protocol_runs_and_scores_a_pixel_agent_end_to_end(tmp_path, monkeypatch):
    from ifo_bench import protocol
    from ifo_bench.cli import main
    from ifo_bench.results import read_results

    monkeypatch.setitem(protocol.STEP_BUDGETS, "InvertedPendulumSwingup", 200)  # the pixel budget: 400
    out = tmp_path / "pixels.csv"
    with overridden(SMALL):  # the run's process is forked from this one and keeps the options
        code = main(["evaluate", "gaifo", "--protocol", "pixels", "--tasks", "InvertedPendulumSwingup", "--seeds", "0",
                     "--output", str(out)])
    (row,) = read_results(out).to_dict("records")
    assert code == 0 and row["status"] == "ok", row["error"]
    assert (row["env_id"], row["obs_type"], row["budget"], row["env_steps"]) == (PIXEL_ID, "pixels", 400, 400)
    assert np.isfinite(row["normalized_score"]) and not row["uses_env_reward"]
