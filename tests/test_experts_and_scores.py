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
    assert main(["demos", "verify", "--tasks", "Hopper"]) == 1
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
    monkeypatch.setattr(references, "REFERENCES_PATH", path)
    references.write_references({"Hopper": {"random": {"mean": 1.0, "std": 0.0}}})
    with pytest.raises(LookupError, match="ifo-bench references compute --tasks Hopper"):
        ifo_bench.normalized_score("IfO/Hopper-v0", [1.0])


@pytest.fixture
def reference_copy(monkeypatch, tmp_path):
    """The shipped references and their checksum, copied and used instead of the package's."""
    import shutil

    path = tmp_path / "references.json"
    shutil.copy(references.REFERENCES_PATH, path)
    shutil.copy(references.checksum_path(), tmp_path / "references.json.sha256")
    monkeypatch.setattr(references, "REFERENCES_PATH", path)
    return path


def test_the_shipped_references_pass_their_checksum():
    assert set(references.load_references()) == set(ifo_bench.TASKS)


def test_an_edited_expert_mean_is_refused(reference_copy):
    """Editing the swing-up's expert mean to -890 made the random policy score 0.759."""
    import json

    table = json.loads(reference_copy.read_text())
    table["InvertedPendulumSwingup"]["expert"]["mean"] = -890.0
    reference_copy.write_text(json.dumps(table, indent=2))
    with pytest.raises(references.ReferencesIntegrityError, match="are corrupt or were modified: expected sha256"):
        ifo_bench.normalized_score("IfO/InvertedPendulumSwingup-v0", -934.85)


@pytest.mark.parametrize("damage, reason", [
    (lambda path: path.with_name("references.json.sha256").unlink(), "have no checksum file"),
    (lambda path: path.write_bytes(path.read_bytes()[:100]), "are corrupt or were modified"),
])
def test_a_damaged_reference_file_is_a_one_line_refusal(reference_copy, damage, reason):
    damage(reference_copy)
    with pytest.raises(references.ReferencesIntegrityError, match=reason) as error:
        references.load_references()
    assert "\n" not in str(error.value) and "git checkout -- ifo_bench/data/references.json" in str(error.value)


def test_a_malformed_but_checksummed_table_is_refused(reference_copy):
    references.write_references({"Hopper": {"random": {"mean": "a lot"}}})
    with pytest.raises(references.ReferencesIntegrityError, match="malformed entry for Hopper"):
        references.load_references()


def test_the_cli_refuses_in_one_line_and_demos_verify_reports_it(reference_copy, capsys):
    from ifo_bench.cli import main

    reference_copy.write_text("{}")
    assert main(["demos", "verify", "--tasks", "Hopper"]) == 1
    assert "references: the frozen references" in capsys.readouterr().out
    assert main(["references", "show"]) == 2
    out = capsys.readouterr().out
    assert "are corrupt or were modified" in out and "Traceback" not in out
