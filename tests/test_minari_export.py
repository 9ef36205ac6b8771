"""The Minari export: the same episodes, seeds and references as the shipped demos."""

import shutil

import numpy as np
import pytest

import ifo_bench
from ifo_bench import demos as demo_module
from ifo_bench.cli import main
from ifo_bench.demos import DemoIntegrityError, load_demos

minari = pytest.importorskip("minari")
from ifo_bench.minari_export import default_dataset_id, export_minari  # noqa: E402

SWINGUP = "IfO/InvertedPendulumSwingup-v0"


def test_round_trip_equals_load_demos(tmp_path):
    dataset = export_minari(SWINGUP, datasets_path=tmp_path, n_demos=3)
    assert dataset.spec.dataset_id == "ifo_bench/InvertedPendulumSwingup/expert-v0"
    assert dataset.total_episodes == 3
    demos = load_demos(SWINGUP, n_demos=3, with_actions=True)
    for episode, demo in zip(dataset.iterate_episodes(), demos, strict=True):
        np.testing.assert_array_equal(episode.observations, demo.observations)
        np.testing.assert_array_equal(episode.actions, demo.actions)
        np.testing.assert_array_equal(episode.rewards, demo.rewards)
        assert bool(episode.terminations[-1]) == demo.terminated and bool(episode.truncations[-1]) == demo.truncated
        assert not episode.terminations[:-1].any() and not episode.truncations[:-1].any()
    seeds = [e["seed"] for e in dataset.storage.get_episode_metadata(range(3))]
    assert seeds == [d.seed for d in demos]
    assert dataset.recover_environment().spec.id == SWINGUP


def test_reference_scores_agree_with_normalized_score(tmp_path):
    dataset = export_minari(SWINGUP, datasets_path=tmp_path, n_demos=1)
    returns = np.array([-500.0, 0.0, 800.0])
    np.testing.assert_allclose(
        minari.get_normalized_score(dataset, returns), ifo_bench.normalized_score(SWINGUP, returns)
    )


def test_pixel_export_is_lossless(tmp_path):
    env_id = ifo_bench.get_env_id("InvertedPendulumSwingup", "pixels")
    dataset = export_minari(env_id, datasets_path=tmp_path, n_demos=1)
    assert dataset.spec.dataset_id == default_dataset_id(env_id) == "ifo_bench/InvertedPendulumSwingup-pixels/expert-v0"
    # a pixel view's new version is another dataset
    v1 = "IfO/InvertedDoublePendulum-pixels-v1"
    assert default_dataset_id(v1) == "ifo_bench/InvertedDoublePendulum-pixels/expert-v1"
    (episode,), (demo,) = list(dataset.iterate_episodes()), load_demos(env_id, n_demos=1)
    assert episode.observations.dtype == np.uint8
    np.testing.assert_array_equal(episode.observations, demo.observations)


def test_two_tasks_share_a_root_and_an_existing_dataset_is_kept(tmp_path, monkeypatch):
    export_minari(SWINGUP, datasets_path=tmp_path, n_demos=1)
    export_minari("IfO/InvertedDoublePendulum-v0", datasets_path=tmp_path, n_demos=1)
    with pytest.raises(ValueError, match="exists already.*another dataset id"):
        export_minari(SWINGUP, datasets_path=tmp_path, n_demos=2)
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    listed = set(minari.list_local_datasets())
    assert listed == {"ifo_bench/InvertedPendulumSwingup/expert-v0", "ifo_bench/InvertedDoublePendulum/expert-v0"}
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".ifo-bench-export-")]  # staging cleaned up


def test_tampered_demos_write_nothing(tmp_path):
    demo_dir = tmp_path / "demos"
    shutil.copytree(demo_module.DEMO_DIR, demo_dir)
    path = demo_dir / "InvertedPendulumSwingup.npz"
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(DemoIntegrityError, match="corrupt or was modified"):
        export_minari(SWINGUP, datasets_path=tmp_path / "minari", demo_dir=demo_dir)
    assert not (tmp_path / "minari").exists()


def test_cli(tmp_path, capsys):
    args = ["demos", "export-minari", "--tasks", "InvertedPendulumSwingup", "--demos", "2", "--output", str(tmp_path)]
    assert main(args) == 0
    assert "minari.load_dataset('ifo_bench/InvertedPendulumSwingup/expert-v0')" in capsys.readouterr().out.replace(
        "\n", ""
    )
    assert main(args) == 1
    assert "exists already" in capsys.readouterr().out


def test_cli_exports_several_tasks_one_dataset_each(tmp_path, capsys):
    args = [
        "demos",
        "export-minari",
        "--tasks",
        "InvertedPendulumSwingup",
        "invertedd",
        "--demos",
        "1",
        "--output",
        str(tmp_path),
    ]
    assert main(args) == 0
    out = capsys.readouterr().out.replace("\n", "")
    assert (
        "'ifo_bench/InvertedPendulumSwingup/expert-v0'" in out and "'ifo_bench/InvertedDoublePendulum/expert-v0'" in out
    )
    assert main(args[:-2] + ["--dataset-id", "mine/x-v0", "--output", str(tmp_path / "b")]) == 2
    assert "--dataset-id names one dataset" in capsys.readouterr().out.replace("\n", "")


def test_cli_reports_tampered_demos_without_a_traceback(tmp_path, capsys, monkeypatch):
    demo_dir = tmp_path / "demos"
    shutil.copytree(demo_module.DEMO_DIR, demo_dir)
    (demo_dir / "InvertedPendulumSwingup.npz").write_bytes(b"not the shipped file")
    monkeypatch.setattr(demo_module, "DEMO_DIR", demo_dir)
    assert main(["demos", "export-minari", "--tasks", "InvertedPendulumSwingup", "--output", str(tmp_path / "m")]) == 1
    out = capsys.readouterr().out.replace("\n", "")
    assert "corrupt or was modified" in out and "ifo-bench demos regenerate --tasks InvertedPendulumSwingup" in out
