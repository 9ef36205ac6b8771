"""Our envs against pybullet-envs-gymnasium 0.6.0 (the envs the GAIfO paper used).

For the same ``reset(seed=...)`` and the same actions (including out-of-range ones, which
both clip), every observation, reward, ``terminated`` and ``truncated`` must agree, over
several episodes starting with the first episode of a fresh env.
"""

import numpy as np
import pytest

from oracle import rollout_pair

pytest.importorskip("pybullet_envs_gymnasium")


@pytest.mark.parametrize("seed", [0, 7])
@pytest.mark.parametrize("action_scale", [1.0, 0.3, 0.0])
def test_matches_reference(task, seed, action_scale):
    episodes, steps = 0, 0
    for kind, ours, theirs in rollout_pair(task, seed=seed, episodes=4, action_scale=action_scale, max_steps=300):
        if kind == "reset":
            episodes += 1
            np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-5, err_msg=f"reset obs, episode {episodes}")
            continue
        steps += 1
        where = f"{task} seed {seed} episode {episodes} step {steps}"
        np.testing.assert_allclose(ours[0], theirs[0], rtol=0, atol=1e-5, err_msg=where)
        assert ours[1] == pytest.approx(theirs[1], abs=1e-6), where
        assert (ours[2], ours[3]) == (theirs[2], theirs[3]), where
    assert episodes == 4 and steps > 4 * 5


def test_swingup_full_length_episode_matches_reference():
    """The swing-up never terminates: compare a whole 1000-step episode, truncation included."""
    last = None
    for kind, ours, theirs in rollout_pair("InvertedPendulumSwingup", seed=3, episodes=1, action_scale=1.0):
        if kind == "step":
            np.testing.assert_allclose(ours[0], theirs[0], rtol=0, atol=1e-5)
            assert ours[1] == pytest.approx(theirs[1], abs=1e-6)
            last = (ours[2], ours[3], theirs[2], theirs[3])
    assert last == (False, True, False, True)
