"""Behaviour of the eight IfO envs: registration, spaces, Gymnasium conventions, input checks."""

import inspect
import re
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import ifo_bench
from ifo_bench.envs import HopperEnv, InvertedDoublePendulumEnv, InvertedPendulumSwingupEnv, Walker2DEnv


def random_rollout(env, seed, steps=40, action_seed=0):
    """The first ``steps`` transitions of a seeded random-action episode."""
    rng = np.random.default_rng(action_seed)
    obs, _ = env.reset(seed=seed)
    trajectory = [obs]
    for _ in range(steps):
        obs, reward, terminated, truncated, _ = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
        trajectory.append((obs, reward, terminated))
        if terminated or truncated:
            break
    return trajectory


def same_trajectory(a, b):
    if len(a) != len(b) or not np.array_equal(a[0], b[0]):
        return False
    return all(np.array_equal(x[0], y[0]) and x[1:] == y[1:] for x, y in zip(a[1:], b[1:], strict=True))


# ---------------------------------------------------------------- registration
def test_eight_ids_registered():
    assert len(ifo_bench.ENV_IDS) == 8
    for task in ifo_bench.TASKS:
        assert ifo_bench.get_env_id(task) in ifo_bench.ENV_IDS
        assert ifo_bench.get_env_id(task, "pixels") in ifo_bench.ENV_IDS
    for env_id in ifo_bench.ENV_IDS:
        assert gym.spec(env_id).max_episode_steps == 1000


def test_register_is_idempotent():
    before = dict(gym.registry)
    ifo_bench.register_envs()
    ifo_bench.register_envs()
    assert dict(gym.registry) == before


def test_module_prefixed_id_from_fresh_process():
    code = (
        "import gymnasium as gym; env = gym.make('ifo_bench:IfO/Hopper-pixels-v0'); print(env.reset(seed=0)[0].shape)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip().splitlines()[-1] == "(4, 64, 64)"


@pytest.mark.parametrize("bad_id", ["IfO/Hoper-v0", "IfO/Hopper-v1", "IfO/NoSuchTask-pixels-v0"])
def test_unknown_id_lists_our_ids(bad_id):
    with pytest.raises(gym.error.Error) as info:
        ifo_bench.make(bad_id)
    assert isinstance(info.value, (gym.error.NameNotFound, gym.error.VersionNotFound))
    for env_id in ifo_bench.ENV_IDS:
        assert env_id in str(info.value)


@pytest.mark.filterwarnings("ignore:.*out of date")  # Gymnasium's own word on an old version
def test_a_retired_version_stays_registered_for_its_rows_but_the_task_names_the_new_one():
    from ifo_bench.envs.registration import ALL_ENV_IDS, RETIRED_ENV_IDS, obs_type_of, task_of, version_of

    assert RETIRED_ENV_IDS == ("IfO/InvertedDoublePendulum-pixels-v0",)
    assert ifo_bench.get_env_id("InvertedDoublePendulum", "pixels") == "IfO/InvertedDoublePendulum-pixels-v1"
    assert set(ALL_ENV_IDS) == set(ifo_bench.ENV_IDS) | set(RETIRED_ENV_IDS)
    for version, env_id in enumerate(("IfO/InvertedDoublePendulum-pixels-v0", "IfO/InvertedDoublePendulum-pixels-v1")):
        assert (task_of(env_id), obs_type_of(env_id)) == ("InvertedDoublePendulum", "pixels")
        assert version_of(env_id) == version
        assert ifo_bench.make(env_id).reset(seed=0)[0].shape == (4, 64, 64)
    assert version_of("IfO/Hopper-v0") == 0
    for unknown in (task_of, version_of):
        with pytest.raises(ValueError, match="unknown ifo-bench id"):
            unknown("IfO/InvertedDoublePendulum-pixels-v2")


@pytest.mark.filterwarnings("ignore:.*out of date")
def test_double_pendulum_pixels_v1_follows_the_cart_and_its_rail_posts_tell_where_it_is(make_env):
    """v1's camera travels with the cart: moving the cart alone along the rail leaves the cart and
    poles where they were in the frame and moves only the posts under the rail; v0's fixed camera
    shows the cart itself move."""
    def frames_with_cart_at(env_id, x):
        env = make_env(env_id).unwrapped
        env.reset(seed=0)
        sim = env.get_sim_state()
        sim[7 + env._slider] = x
        return env.render_sim_state(sim).astype(int)

    v1 = [frames_with_cart_at("IfO/InvertedDoublePendulum-pixels-v1", x) for x in (-0.3, 0.3)]
    v0 = [frames_with_cart_at("IfO/InvertedDoublePendulum-pixels-v0", x) for x in (-0.3, 0.3)]
    rail_row = int(np.argmin(v1[0][:, :8].mean(axis=1)))  # the rail: the darkest row at the frame's edge
    assert 32 < rail_row < 63
    np.testing.assert_array_equal(v1[0][:rail_row - 1], v1[1][:rail_row - 1])  # cart and poles stay put
    assert (v1[0][rail_row + 2:] != v1[1][rail_row + 2:]).any()  # the posts under the rail move
    assert (v0[0][:rail_row - 1] != v0[1][:rail_row - 1]).any()  # the fixed camera: the cart moves


# ---------------------------------------------------------------- spaces and conventions
def test_check_env_passes(any_env_id, make_env):
    env = make_env(any_env_id, render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*infinity.*")  # pendulum velocities are unbounded
        check_env(env.unwrapped)


def test_state_observation(task, make_env):
    env = make_env(ifo_bench.get_env_id(task))
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs) and obs.dtype == np.float32
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs)
    terms = {k: v for k, v in info.items() if k.startswith("reward_")}
    assert terms, "reward terms belong in info"
    assert sum(terms.values()) == pytest.approx(reward)


def test_pixel_observation_is_a_stack_of_four_frames(task, make_env):
    env = make_env(ifo_bench.get_env_id(task, "pixels"))
    assert env.observation_space.shape == (4, 64, 64) and env.observation_space.dtype == np.uint8
    obs, info = env.reset(seed=0)
    assert obs.shape == (4, 64, 64) and obs.dtype == np.uint8
    assert all(np.array_equal(obs[0], obs[k]) for k in range(4)), "after reset every slot holds the first frame"
    assert obs.min() < obs.max(), "the frame shows something"
    rng = np.random.default_rng(0)
    frames = [obs[-1]]
    for _ in range(6):
        new, _, terminated, _, info = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
        frames.append(new[-1])
        np.testing.assert_array_equal(new[:-1], obs[1:])  # shifted left, newest last
        assert info["state"].shape == env.unwrapped.state_space.shape
        obs = new
        if terminated:
            break
    assert any(not np.array_equal(frames[0], f) for f in frames[1:]), "frames change as the robot moves"


def test_pixel_env_dynamics_equal_state_env(task, make_env):
    pixels, state = make_env(ifo_bench.get_env_id(task, "pixels")), make_env(ifo_bench.get_env_id(task))
    _, info = pixels.reset(seed=4)
    obs, _ = state.reset(seed=4)
    rng = np.random.default_rng(1)
    for _ in range(30):
        a = rng.uniform(-1, 1, state.action_space.shape).astype(np.float32)
        _, r_pix, term_pix, _, info = pixels.step(a)
        obs, r, term, _, _ = state.step(a)
        np.testing.assert_array_equal(info["state"], obs)
        assert (r_pix, term_pix) == (r, term)
        if term:
            break


def test_render_rgb_array(task, make_env):
    env = make_env(ifo_bench.get_env_id(task), render_mode="rgb_array")
    env.reset(seed=0)
    image = env.render()
    assert image.shape == (240, 320, 3) and image.dtype == np.uint8


def test_state_env_without_render_mode_cannot_render_frames(make_env):
    env = make_env("IfO/Hopper-v0")
    env.reset(seed=0)
    assert env.render() is None
    with pytest.raises(RuntimeError, match="pixels"):
        env.unwrapped.render_frame()


# ---------------------------------------------------------------- determinism and isolation
def test_same_seed_same_episode(any_env_id, make_env):
    a, b = make_env(any_env_id), make_env(any_env_id)
    assert same_trajectory(random_rollout(a, seed=11), random_rollout(b, seed=11))
    assert same_trajectory(random_rollout(a, seed=11), random_rollout(a, seed=11)), (
        "reseeding an used env repeats the episode"
    )
    assert not same_trajectory(random_rollout(a, seed=11), random_rollout(a, seed=12))


def test_two_envs_in_one_process_do_not_share_state(task, make_env):
    solo = random_rollout(make_env(ifo_bench.get_env_id(task)), seed=5, action_seed=1)
    a, b = make_env(ifo_bench.get_env_id(task)), make_env(ifo_bench.get_env_id(task))
    rng_a, rng_b = np.random.default_rng(1), np.random.default_rng(99)
    obs, _ = a.reset(seed=5)
    b.reset(seed=6)
    interleaved = [obs]
    for _ in range(40):
        b.step(rng_b.uniform(-1, 1, b.action_space.shape).astype(np.float32))  # disturb the other env
        obs, reward, terminated, truncated, _ = a.step(rng_a.uniform(-1, 1, a.action_space.shape).astype(np.float32))
        interleaved.append((obs, reward, terminated))
        if terminated or truncated:
            break
    assert same_trajectory(solo, interleaved)


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec(mode):
    envs = gym.make_vec("IfO/Hopper-v0", num_envs=2, vectorization_mode=mode)
    obs, _ = envs.reset(seed=[1, 2])
    assert obs.shape == (2, 15)
    for _ in range(50):  # long enough for sub-envs to terminate and autoreset
        obs, rewards, terminated, truncated, info = envs.step(envs.action_space.sample())
    assert obs.shape == (2, 15) and rewards.shape == (2,)
    envs.close()


def test_make_vec_pixels():
    envs = gym.make_vec("IfO/InvertedPendulumSwingup-pixels-v0", num_envs=2, vectorization_mode="async")
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (2, 4, 64, 64) and obs.dtype == np.uint8
    envs.close()


# ---------------------------------------------------------------- simulator state and re-rendering
def test_rerender_from_stored_state_is_byte_identical(task, make_env):
    live = make_env(ifo_bench.get_env_id(task, "pixels"))
    fresh = make_env(ifo_bench.get_env_id(task, "pixels")).unwrapped  # never reset
    obs, _ = live.reset(seed=2)
    np.testing.assert_array_equal(fresh.render_sim_state(live.unwrapped.get_sim_state()), obs[-1])
    rng = np.random.default_rng(3)
    for _ in range(25):
        obs, _, terminated, _, _ = live.step(rng.uniform(-1, 1, live.action_space.shape).astype(np.float32))
        np.testing.assert_array_equal(fresh.render_sim_state(live.unwrapped.get_sim_state()), obs[-1])
        if terminated:
            break


def test_set_sim_state_rejects_wrong_shape(make_env):
    env = make_env("IfO/Hopper-pixels-v0").unwrapped
    with pytest.raises(ValueError, match="sim_state has shape"):
        env.set_sim_state(np.zeros(3))


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "bad_action, message",
    [
        (np.zeros(7, dtype=np.float32), "shape"),
        (np.zeros((1, 3), dtype=np.float32), "shape"),
        (np.array([0.0, np.nan, 0.0], dtype=np.float32), "NaN"),
        (np.array([np.inf, 0.0, 0.0], dtype=np.float32), "inf"),
        ("not an action", "numeric"),
    ],
)
def test_bad_action_raises_and_leaves_env_usable(bad_action, message, make_env):
    env = make_env("IfO/Hopper-v0")
    reference = random_rollout(make_env("IfO/Hopper-v0"), seed=0, steps=10)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        env.step(bad_action)
    # The failed step changed nothing: the episode continues exactly as without it.
    rng = np.random.default_rng(0)
    for expected in reference[1:]:
        obs, reward, terminated, _, _ = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
        np.testing.assert_array_equal(obs, expected[0])
        if terminated:
            break


def test_unknown_obs_type():
    with pytest.raises(ValueError, match="obs_type"):
        gym.make("IfO/Hopper-v0", obs_type="depth")


def _pixel_ids():
    from golden_frames import PIXEL_IDS

    return PIXEL_IDS


@pytest.mark.filterwarnings("ignore:.*out of date")  # a retired version's own warning
@pytest.mark.parametrize("env_id", _pixel_ids())
def test_pixel_reset_frames_match_the_golden_checksums(env_id):
    import json

    from golden_frames import GOLDEN, frame_digests

    expected = json.loads(GOLDEN.read_text())[env_id]
    assert frame_digests(env_id) == expected, (
        f"{env_id}'s reset frame (seed 0) differs from tests/golden_frames.json: the camera, lighting or "
        "rendering changed. If on purpose: python tests/golden_frames.py --update, and say why in the commit"
    )


def test_walker_observations_are_clipped_at_five(make_env):
    # bang-bang torques drive some of Hopper's (0.1-scaled) joint speeds past 5 within 3,000 steps:
    # the observation holds them at the bound, as the reference does
    env = make_env("IfO/Hopper-v0")
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    largest = 0.0
    for _ in range(3000):
        obs, _, terminated, truncated, _ = env.step(np.sign(rng.uniform(-1, 1, 3)).astype(np.float32))
        assert env.observation_space.contains(obs)
        largest = max(largest, float(np.abs(obs).max()))
        if terminated or truncated:
            env.reset()
    assert largest == 5.0


def test_render_fps_follows_the_env_step(any_env_id, make_env):
    env = make_env(any_env_id)
    assert env.metadata["render_fps"] == round(1.0 / env.unwrapped.dt)


def test_reset_info_has_the_diagnostic_keys_that_step_gives(any_env_id, make_env):
    env = make_env(any_env_id)
    _, reset_info = env.reset(seed=0)
    _, _, _, _, step_info = env.step(env.action_space.sample())
    diagnostics = {k for k in step_info if not k.startswith("reward_")}
    assert diagnostics >= {"x_position"}
    assert set(reset_info) == diagnostics
    assert all(np.isfinite(v).all() for v in reset_info.values())


@pytest.mark.parametrize("cls", [HopperEnv, Walker2DEnv, InvertedPendulumSwingupEnv, InvertedDoublePendulumEnv])
def test_env_class_docstring_is_a_gymnasium_spec_sheet(cls):
    doc = cls.__doc__
    headings = ["Description", "Action Space", "Observation Space", "Rewards", "Starting State", "Episode End",
                "Arguments", "Version History"]
    positions = [doc.find(f"## {h}") for h in headings]
    assert -1 not in positions and positions == sorted(positions), f"{cls.__name__} lacks or misorders {headings}"
    arguments = doc[doc.find("## Arguments"):doc.find("## Version History")]
    for name in inspect.signature(cls.__init__).parameters:
        if name != "self":
            assert f"`{name}`" in arguments, f"{cls.__name__}'s Arguments table does not list {name}"


def _table_rows(doc: str, heading: str) -> list[list[str]]:
    section = re.split(r"\n\s*## ", doc[doc.find(f"## {heading}"):])[0]
    lines = [line.strip() for line in section.splitlines() if line.strip().startswith("|")]
    return [[cell.strip() for cell in line.strip("|").split("|")] for line in lines[2:]]  # past header and rule


@pytest.mark.parametrize("cls", [HopperEnv, Walker2DEnv, InvertedPendulumSwingupEnv, InvertedDoublePendulumEnv])
def test_the_spec_sheets_tables_match_the_spaces_and_are_written_in_the_class(cls):
    """Gymnasium v5's action and observation tables: one row per entry, the bounds of the
    space; the sheet was assembled at import from shared pieces, so a class's source was not its spec."""
    env = cls()
    actions = _table_rows(cls.__doc__, "Action Space")
    assert [row[0] for row in actions] == [str(i) for i in range(env.action_space.shape[0])]
    assert all((row[2], row[3]) == ("-1", "1") for row in actions)
    observations = _table_rows(cls.__doc__, "Observation Space")
    assert [row[0] for row in observations] == [str(i) for i in range(env.observation_space.shape[0])]
    low, high = env.observation_space.low, env.observation_space.high
    for row, lo, hi in zip(observations, low, high, strict=True):
        assert float(row[2]) >= lo and float(row[3]) <= hi, (cls.__name__, row)  # within the space's bounds
    env.close()
    assert "## Action Space" in inspect.getsource(cls) and "## Arguments" in inspect.getsource(cls)


def test_every_env_pickles_into_an_equal_new_env(any_env_id, make_env):
    import pickle

    env = make_env(any_env_id)
    clone = pickle.loads(pickle.dumps(env))
    try:
        assert type(clone.unwrapped) is type(env.unwrapped) and clone.observation_space == env.observation_space
        assert same_trajectory(random_rollout(env, seed=3, steps=20), random_rollout(clone, seed=3, steps=20))
    finally:
        clone.close()


def _section(cls, heading: str) -> str:
    doc = cls.__doc__
    return re.split(r"\n\s*## ", doc[doc.find(f"## {heading}"):])[0]


def test_the_sections_the_spec_sheets_share_say_the_same_in_each():
    """Each sheet is written in full in its class (as Gymnasium's v5 envs are), so the sections the tasks
    share are written four times (or twice, the walkers'): they must not drift apart."""
    classes = [HopperEnv, Walker2DEnv, InvertedPendulumSwingupEnv, InvertedDoublePendulumEnv]
    for heading in ("Pixel Observation Space", "Arguments", "Version History"):
        # a later version's entry (the double pendulum's pixels-v1) is its task's own
        texts = {" ".join(_section(cls, heading).split("* pixels-v1")[0].split()) for cls in classes}
        texts = {re.sub(r"IfO/\w+-(pixels-v\d)?|``\w+BulletEnv-v0``", "ID", text) for text in texts}  # its own id
        assert len(texts) == 1, f"the {heading} sections differ: {texts}"
    for heading in ("Rewards", "Starting State", "Episode End", "Info"):
        assert _section(HopperEnv, heading) == _section(Walker2DEnv, heading), heading
