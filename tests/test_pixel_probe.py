"""scripts/pixel_probe.py, the observation diagnostic of issue 25: its default view is the
registered pixel task, its diagnostic camera really moves, and its probe reads a state that
is there (the low-dim control), so a low R^2 on frames is about the frames, not the probe."""

import importlib.util
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import ifo_bench

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"


@pytest.fixture(scope="module")
def probe():
    sys.path.insert(0, str(SCRIPTS))  # the script imports its neighbours the way scripts/ runs them
    try:
        spec = importlib.util.spec_from_file_location("pixel_probe", SCRIPTS / "pixel_probe.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules["pixel_probe"] = module  # its dataclasses look their module up there
        spec.loader.exec_module(module)
        yield module
    finally:
        sys.modules.pop("pixel_probe", None)
        sys.path.remove(str(SCRIPTS))


def _frames(env, steps=5):
    obs, _ = env.reset(seed=3)
    frames = [obs]
    for _ in range(steps):
        obs, *_ = env.step(np.full(env.action_space.shape, 0.2, dtype=np.float32))
        frames.append(obs)
    env.close()
    return np.stack(frames)


def test_the_default_view_is_the_registered_task(probe):
    registered = gym.make(ifo_bench.get_env_id("InvertedDoublePendulum", "pixels"))
    assert np.array_equal(_frames(probe.make_env("InvertedDoublePendulum", probe.View())), _frames(registered))


@pytest.mark.filterwarnings("ignore:.*out of date")
def test_the_double_pendulums_pixels_v1_is_the_view_the_probe_found_on_v0(probe):
    """pixels-v1 registers the diagnostic view that DAgger learned from (v0's camera at 1.3 m,
    following the cart, with the rail markers): frame for frame the same."""
    found = probe.View(distance=1.3, follow=True, markers=True, version=0)
    registered = gym.make("IfO/InvertedDoublePendulum-pixels-v1")
    assert np.array_equal(_frames(probe.make_env("InvertedDoublePendulum", found)), _frames(registered))


@pytest.mark.filterwarnings("ignore:.*out of date")
def test_a_diagnostic_camera_changes_the_frames_and_follows_the_cart(probe):
    task = "InvertedDoublePendulum"
    default = _frames(probe.make_env(task, probe.View(version=0)))
    closer = probe.make_env(task, probe.View(distance=1.3, follow=True, version=0))
    assert closer.unwrapped.camera.distance == 1.3 and closer.unwrapped.camera.follow_x
    assert not np.array_equal(_frames(closer), default)
    # the class's camera, the registered task's, is left as it was
    assert type(closer.unwrapped).camera.distance != 1.3


def test_the_probe_reads_the_low_dim_state_it_is_given(probe):
    data = probe.record("InvertedPendulumSwingup", probe.View(state=True), episodes=8,
                        noise=[0.0, 0.5], seed=100, max_steps=60)
    assert data.frames.shape == data.states.shape and data.clean.any() and not data.clean.all()
    scores = probe.fit_probe(data, epochs=30, seed=100)
    assert (scores["r2"] > 0.9).all(), scores["r2"]


@pytest.mark.filterwarnings("ignore:.*out of date")
def test_rail_markers_show_in_the_frames_and_leave_the_physics_alone(probe):
    task = "InvertedDoublePendulum"
    runs = {}
    for markers in (False, True):
        env = probe.make_env(task, probe.View(distance=1.3, follow=True, markers=markers, version=0))
        obs, info = env.reset(seed=5)
        frames, states = [obs], [info["state"]]
        for _ in range(5):
            obs, _, _, _, info = env.step(np.full(env.action_space.shape, 0.3, dtype=np.float32))
            frames.append(obs)
            states.append(info["state"])
        env.close()
        runs[markers] = (np.stack(frames), np.stack(states))
    assert not np.array_equal(runs[True][0], runs[False][0])
    assert np.array_equal(runs[True][1], runs[False][1])


@pytest.mark.slow
def test_dagger_from_the_state_holds_the_double_pendulum_after_one_round(probe):
    """The control that makes the frames' failure mean something: the same DAgger on the low-dim
    state learns the task at once (1.00 after one round on tuning seed 100)."""
    rows = probe.dagger("InvertedDoublePendulum", probe.View(state=True), rounds=1, episodes=10, epochs=5, seed=100)
    assert [row["acting"] for row in rows] == ["expert", "policy"]
    assert rows[0]["score"] > 0.95 and rows[1]["score"] > 0.9, rows
