"""Frozen experts, reference returns and the normalized score."""

import numpy as np
import pytest
import torch

import ifo_bench
from ifo_bench import experts, references

#: The issue's thresholds: about the best rl-baselines3-zoo returns for these tasks.
EXPERT_TARGETS = {"InvertedPendulumSwingup": 880, "InvertedDoublePendulum": 9300, "Hopper": 2600, "Walker2D": 2200}


def test_load_expert_acts(shipped_task, make_env):
    expert = ifo_bench.load_expert(ifo_bench.get_env_id(shipped_task))
    env = make_env(ifo_bench.get_env_id(shipped_task))
    obs, _ = env.reset(seed=0)
    action = expert(obs)
    assert action.shape == env.action_space.shape and action.dtype == np.float32
    assert env.action_space.contains(action)
    batch = expert(np.stack([obs, obs]))
    assert batch.shape == (2, *env.action_space.shape)
    np.testing.assert_allclose(batch[0], action, rtol=0, atol=1e-6)  # BLAS may sum a batch in another order
    assert isinstance(expert(torch.as_tensor(obs)), torch.Tensor)


def test_pixel_id_gives_the_task_expert():
    state = ifo_bench.load_expert("IfO/InvertedPendulumSwingup-v0")
    pixels = ifo_bench.load_expert("IfO/InvertedPendulumSwingup-pixels-v0")
    obs = np.zeros(5, dtype=np.float32)
    np.testing.assert_array_equal(state(obs), pixels(obs))


def test_expert_file_needs_torch_only(shipped_task):
    blob = torch.load(experts.expert_path(ifo_bench.get_env_id(shipped_task)), weights_only=True)
    assert {"obs_mean", "obs_var", "layers", "sizes", "activation"} <= set(blob)


def test_missing_expert_says_how_to_get_one(monkeypatch, tmp_path):
    monkeypatch.setattr(experts, "EXPERT_DIR", tmp_path)
    with pytest.raises(FileNotFoundError, match="train_expert.py --task Hopper"):
        ifo_bench.load_expert("IfO/Hopper-v0")


def test_a_tampered_expert_is_refused_naming_the_file_and_the_fix(monkeypatch, tmp_path, capsys):
    from ifo_bench.cli import main

    blob = torch.load(experts.expert_path("IfO/Hopper-v0"), weights_only=True)
    first = next(iter(blob["layers"]))
    blob["layers"][first] = torch.zeros_like(blob["layers"][first])  # a zeroed layer
    monkeypatch.setattr(experts, "EXPERT_DIR", tmp_path)
    torch.save(blob, tmp_path / "Hopper.pt")
    with pytest.raises(experts.ExpertIntegrityError, match="Hopper.pt is corrupt or was modified.*git checkout"):
        ifo_bench.load_expert("IfO/Hopper-v0")
    assert ifo_bench.load_expert("IfO/Hopper-v0", verify=False) is not None  # what export and regenerate use
    assert main(["demos", "verify", "--task", "Hopper"]) == 1
    assert "FAILED" in capsys.readouterr().out


def test_frozen_references_meet_targets(shipped_task):
    refs = references.load_references()[shipped_task]
    for kind in ("random", "expert"):
        assert refs[kind]["episodes"] == 100 and "command" in refs[kind] and refs[kind]["std"] >= 0
    assert refs["expert"]["mean"] >= EXPERT_TARGETS[shipped_task]
    assert refs["random"]["mean"] < refs["expert"]["mean"]


def test_random_reference_is_reproducible(shipped_task):
    """The frozen random return is what the recorded command computes."""
    returns = references.random_returns(shipped_task, references.RANDOM_SEEDS)
    assert np.mean(returns) == pytest.approx(references.load_references()[shipped_task]["random"]["mean"], abs=1e-9)


@pytest.mark.slow
def test_expert_reference_is_reproducible(shipped_task):
    returns = references.expert_returns(shipped_task)
    assert np.mean(returns) == pytest.approx(references.load_references()[shipped_task]["expert"]["mean"], abs=1e-9)


def test_normalized_score(shipped_task):
    random, expert = ifo_bench.reference_returns(ifo_bench.get_env_id(shipped_task))
    assert ifo_bench.normalized_score(ifo_bench.get_env_id(shipped_task), random) == pytest.approx(0.0)
    assert ifo_bench.normalized_score(ifo_bench.get_env_id(shipped_task), expert) == pytest.approx(1.0)
    both = ifo_bench.normalized_score(ifo_bench.get_env_id(shipped_task), [random, expert])
    np.testing.assert_allclose(both, [0.0, 1.0])
    beyond = ifo_bench.normalized_score(ifo_bench.get_env_id(shipped_task), 2 * expert - random)
    assert beyond == pytest.approx(2.0), "not clipped"
    pixel = ifo_bench.normalized_score(ifo_bench.get_env_id(shipped_task, "pixels"), expert)
    assert pixel == pytest.approx(1.0), "a pixel id uses its task's references"


def test_normalized_score_bad_input():
    with pytest.raises(ValueError, match="unknown ifo-bench id"):
        ifo_bench.normalized_score("IfO/Nope-v0", [1.0])
    with pytest.raises(ValueError, match="no returns"):
        ifo_bench.normalized_score("IfO/InvertedPendulumSwingup-v0", [])
    with pytest.raises(ValueError, match="non-finite"):
        ifo_bench.normalized_score("IfO/InvertedPendulumSwingup-v0", [np.nan])


def test_missing_reference_says_how_to_compute_it(monkeypatch, tmp_path):
    path = tmp_path / "references.json"
    path.write_text('{"Hopper": {"random": {"mean": 1.0, "std": 0.0}}}')
    monkeypatch.setattr(references, "REFERENCES_PATH", path)
    with pytest.raises(LookupError, match="ifo-bench references compute --task Hopper"):
        ifo_bench.normalized_score("IfO/Hopper-v0", [1.0])
