"""The frozen demonstrations: format, state-only default, round trips, integrity, regeneration."""

import shutil

import numpy as np
import pytest

import ifo_bench
from ifo_bench import demos as demo_module
from ifo_bench.demo_check import expert_action_gap
from ifo_bench.demo_recording import regenerate
from ifo_bench.demos import N_DEMOS, DemoIntegrityError, load_demos, read_manifest, verify_task
from ifo_bench.experts import expert_sha256


def test_all_four_tasks_ship_expert_references_and_demos():
    from shipped import SHIPPED_TASKS

    assert SHIPPED_TASKS == list(ifo_bench.TASKS)


def test_every_task_ships_fifty_demos(shipped_task):
    manifest = read_manifest(shipped_task)
    arrays = verify_task(shipped_task)
    assert manifest["episodes"] == len(arrays["episode_lengths"]) >= N_DEMOS
    assert manifest["seeds"] == [demo_module.DEMO_SEED_BASE + i for i in range(manifest["episodes"])]
    assert manifest["expert"]["sha256"] == expert_sha256(ifo_bench.get_env_id(shipped_task))
    for key in ("command", "versions", "files", "lengths", "returns"):
        assert key in manifest


def test_shipped_data_is_small():
    sizes = [p.stat().st_size for p in demo_module.DEMO_DIR.parent.rglob("*") if p.is_file()]
    assert sum(sizes) < 40 * 2**20


def test_state_only_by_default(shipped_task, make_env):
    trajectories = load_demos(ifo_bench.get_env_id(shipped_task), n_demos=3)
    assert len(trajectories) == 3
    env = make_env(ifo_bench.get_env_id(shipped_task))
    for traj in trajectories:
        assert traj.actions is None
        assert traj.observations.shape == (len(traj) + 1, *env.observation_space.shape)
        assert traj.observations.dtype == np.float32
        assert traj.terminated or traj.truncated


def test_actions_only_by_opt_in(shipped_task, make_env):
    (traj,) = load_demos(ifo_bench.get_env_id(shipped_task), n_demos=1, with_actions=True)
    assert traj.actions.shape == (len(traj), make_env(ifo_bench.get_env_id(shipped_task)).action_space.shape[0])


def test_replaying_recorded_actions_reproduces_the_demo(shipped_task, make_env):
    """Determinism round trip: same seed + same actions -> the stored observations and rewards."""
    (traj,) = load_demos(ifo_bench.get_env_id(shipped_task), n_demos=1, with_actions=True)
    env = make_env(ifo_bench.get_env_id(shipped_task))
    obs, _ = env.reset(seed=traj.seed)
    np.testing.assert_array_equal(obs, traj.observations[0])
    for t, action in enumerate(traj.actions):
        obs, reward, terminated, truncated, _ = env.step(action)
        np.testing.assert_array_equal(obs, traj.observations[t + 1])
        assert reward == traj.rewards[t]
    assert (terminated, truncated) == (traj.terminated, traj.truncated)


def test_pixel_demos_equal_what_the_pixel_env_shows(shipped_task, make_env):
    """Re-rendered from stored states, byte-identical to stepping the pixel env (first 150 steps)."""
    (pix,) = load_demos(ifo_bench.get_env_id(shipped_task, "pixels"), n_demos=1)
    (traj,) = load_demos(ifo_bench.get_env_id(shipped_task), n_demos=1, with_actions=True)
    assert pix.observations.shape == (len(traj) + 1, 4, 64, 64) and pix.observations.dtype == np.uint8
    np.testing.assert_array_equal(pix.rewards, traj.rewards)
    env = make_env(ifo_bench.get_env_id(shipped_task, "pixels"))
    obs, _ = env.reset(seed=traj.seed)
    np.testing.assert_array_equal(obs, pix.observations[0])
    for t, action in enumerate(traj.actions[:150]):
        obs, *_ = env.step(action)
        np.testing.assert_array_equal(obs, pix.observations[t + 1])


def test_expert_demos_are_expert_level(shipped_task):
    manifest = read_manifest(shipped_task)
    random, expert = ifo_bench.reference_returns(ifo_bench.get_env_id(shipped_task))
    assert np.mean(manifest["returns"]) > random + 0.9 * (expert - random)


def test_bad_n():
    with pytest.raises(ValueError, match="demonstrations"):
        load_demos("IfO/InvertedPendulumSwingup-v0", n_demos=0)
    with pytest.raises(ValueError, match="unknown ifo-bench id"):
        load_demos("IfO/Nope-v0")


# ---------------------------------------------------------------- integrity
@pytest.fixture
def demo_copy(tmp_path):
    for path in demo_module.DEMO_DIR.iterdir():
        shutil.copy(path, tmp_path / path.name)
    return tmp_path


def test_tampered_file_is_refused(demo_copy):
    path = demo_copy / "InvertedPendulumSwingup.npz"
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    expected = read_manifest("InvertedPendulumSwingup")["files"]["InvertedPendulumSwingup.npz"]
    with pytest.raises(DemoIntegrityError) as info:
        load_demos("IfO/InvertedPendulumSwingup-v0", directory=demo_copy)
    message = str(info.value)
    assert str(path) in message and expected in message and "got" in message
    assert "ifo-bench demos regenerate --tasks InvertedPendulumSwingup" in message


def test_truncated_file_is_refused(demo_copy):
    path = demo_copy / "InvertedPendulumSwingup.npz"
    path.write_bytes(path.read_bytes()[:1000])
    with pytest.raises(DemoIntegrityError, match="corrupt or was modified"):
        load_demos("IfO/InvertedPendulumSwingup-pixels-v0", directory=demo_copy)


def test_missing_file_is_refused(demo_copy):
    (demo_copy / "InvertedPendulumSwingup.npz").unlink()
    with pytest.raises(DemoIntegrityError, match="InvertedPendulumSwingup.npz is missing"):
        load_demos("IfO/InvertedPendulumSwingup-v0", directory=demo_copy)


def test_manifest_that_lies_about_returns_is_refused(demo_copy):
    import json

    path = demo_copy / "InvertedPendulumSwingup.json"
    manifest = json.loads(path.read_text())
    manifest["returns"][0] += 100.0
    path.write_text(json.dumps(manifest))
    with pytest.raises(DemoIntegrityError, match="does not describe"):
        verify_task("InvertedPendulumSwingup", demo_copy)


def test_cli_verify(capsys, monkeypatch, demo_copy):
    from ifo_bench.cli import main
    from shipped import SHIPPED_TASKS

    assert main(["demos", "verify", "--tasks", *SHIPPED_TASKS]) == 0
    (demo_copy / "InvertedPendulumSwingup.npz").write_bytes(b"garbage")
    monkeypatch.setattr(demo_module, "DEMO_DIR", demo_copy)
    assert main(["demos", "verify", "--tasks", *SHIPPED_TASKS]) == 1
    assert "InvertedPendulumSwingup: demo file" in capsys.readouterr().out


# ---------------------------------------------------------------- regeneration
def test_regenerate_short_reproduces_shipped_episodes(tmp_path, shipped_task):
    """On any CPU: byte for byte where this CPU computes the expert bit for bit as the
    machine that made the shipped file, within the cross-CPU tolerances elsewhere."""
    comparison = regenerate(shipped_task, 2, tmp_path)
    assert comparison.same, comparison.message
    shipped = verify_task(shipped_task)
    assert comparison.exact == (expert_action_gap(shipped_task, shipped, 2) == 0.0), comparison.message
    first = (tmp_path / f"{shipped_task}.npz").read_bytes()
    assert regenerate(shipped_task, 2, tmp_path).same
    assert (tmp_path / f"{shipped_task}.npz").read_bytes() == first, "regeneration is byte-stable on one machine"


def test_regenerated_demos_equal_themselves_byte_for_byte(tmp_path, shipped_task):
    """The exact tier, on every CPU: a file made on this machine is its own reference."""
    reference, again = tmp_path / "reference", tmp_path / "again"
    regenerate(shipped_task, 1, reference)
    comparison = regenerate(shipped_task, 1, again, reference_dir=reference)
    assert comparison.same and comparison.exact, comparison.message
    assert "byte for byte" in comparison.message


def _perturbed_expert(monkeypatch, task: str, scale: float) -> None:
    """Make ``load_expert`` return the frozen expert with its weights scaled by
    ``1 + scale * N(0, 1)`` (a slightly different expert)."""
    import torch

    from ifo_bench import demo_recording, experts

    load = experts.load_expert

    def load_perturbed(env_id, **kwargs):
        policy = load(env_id, **kwargs)
        generator = torch.Generator().manual_seed(0)
        with torch.no_grad():
            for weight in policy.net.parameters():
                weight.mul_(1 + scale * torch.randn(weight.shape, generator=generator))
        return policy

    for module in (experts, demo_recording):  # where the recording and the checks look it up
        monkeypatch.setattr(module, "load_expert", load_perturbed)


def test_demos_of_a_slightly_perturbed_expert_are_refused(tmp_path, monkeypatch, shipped_task):
    """A reference file made by an expert whose weights differ by 1e-4 of themselves is not the
    frozen expert's: refused in the tolerance tier although each episode's start matches."""
    with monkeypatch.context() as patch:
        _perturbed_expert(patch, shipped_task, 1e-4)
        regenerate(shipped_task, 2, tmp_path / "perturbed")
    comparison = regenerate(shipped_task, 2, tmp_path / "frozen", reference_dir=tmp_path / "perturbed")
    assert not comparison.same and not comparison.exact, comparison.message
    assert "OUTSIDE the cross-CPU tolerance" in comparison.message and "did not make" in comparison.message


def test_the_tolerance_tier_admits_another_cpus_rounding(tmp_path, shipped_task):
    """A reference whose actions are off by a few ulps (what another CPU's float kernels make
    of the same expert on the same states) is accepted in the tolerance tier, not the exact one."""
    reference = tmp_path / "reference"
    regenerate(shipped_task, 2, reference)
    arrays = verify_task(shipped_task, reference)
    actions = arrays["actions"]
    for _ in range(3):
        actions = np.nextafter(actions, np.float32(np.inf), dtype=np.float32)
    _rewrite(reference, shipped_task, {**arrays, "actions": actions})
    comparison = regenerate(shipped_task, 2, tmp_path / "new", reference_dir=reference)
    assert comparison.same and not comparison.exact, comparison.message


def _rewrite(directory, task: str, arrays) -> None:
    """Replace a demo file's arrays and update its manifest's sha256 (a consistent file)."""
    import json

    from ifo_bench.fileio import deterministic_npz_bytes, sha256_of

    (directory / f"{task}.npz").write_bytes(deterministic_npz_bytes(arrays))
    path = directory / f"{task}.json"
    manifest = json.loads(path.read_text())
    manifest["files"] = {f"{task}.npz": sha256_of(directory / f"{task}.npz")}
    path.write_text(json.dumps(manifest))


def test_a_new_manifest_records_the_cpu_kind_that_made_it(tmp_path):
    import torch

    regenerate("InvertedDoublePendulum", 1, tmp_path)
    made_on = read_manifest("InvertedDoublePendulum", tmp_path)["made_on"]
    assert made_on["torch_cpu_capability"] == torch.backends.cpu.get_cpu_capability()
    assert made_on["vendor"] and set(made_on) == {"vendor", "model", "torch_cpu_capability"}


@pytest.mark.slow
def test_regenerate_full_reproduces_the_shipped_file(tmp_path, shipped_task):
    """All 50 episodes: the whole file byte for byte in the exact tier, else within tolerance."""
    comparison = regenerate(shipped_task, read_manifest(shipped_task)["episodes"], tmp_path)
    assert comparison.same, comparison.message


def test_cli_regenerate_names_its_tier(tmp_path, capsys):
    from ifo_bench.cli import main

    assert (
        main(["demos", "regenerate", "--tasks", "InvertedDoublePendulum", "--demos", "1", "--output", str(tmp_path)])
        == 0
    )
    out = " ".join(capsys.readouterr().out.split())
    assert "InvertedDoublePendulum, the first 1 episode:" in out
    assert ("byte for byte" in out) or ("within the cross-CPU tolerance" in out)
