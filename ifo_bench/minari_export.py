"""Export the frozen demonstrations as a Minari dataset (optional extra ``minari``).

For users of the Farama offline-RL ecosystem: ``minari.load_dataset(...)`` then gives the
same episodes as :func:`ifo_bench.load_demos`, with the frozen random and expert returns as
the dataset's ``ref_min_score`` / ``ref_max_score`` (so ``minari.get_normalized_score``
agrees with :func:`ifo_bench.normalized_score`). Minari's format requires actions, so the
dataset holds the expert's actions: an imitation-from-observation method must not read them.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import warnings
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

from ifo_bench import __version__
from ifo_bench.demos import load_demos, read_manifest
from ifo_bench.envs.registration import obs_type_of, task_of, version_of
from ifo_bench.references import reference_returns

if TYPE_CHECKING:
    import minari

NAMESPACE = "ifo_bench"


def default_dataset_id(env_id: str) -> str:
    """``ifo_bench/<task>[-pixels]/expert-vN``: Minari's ``namespace/env_name/dataset-vN``, N the
    version of the env id (a pixel view's new version renders other frames: another dataset)."""
    suffix = "-pixels" if obs_type_of(env_id) == "pixels" else ""
    return f"{NAMESPACE}/{task_of(env_id)}{suffix}/expert-v{version_of(env_id)}"


@contextmanager
def _datasets_root(path: Path):
    """Minari reads its dataset folder from ``MINARI_DATASETS_PATH`` at call time."""
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(path)
    try:
        yield
    finally:
        if old is None:
            del os.environ["MINARI_DATASETS_PATH"]
        else:
            os.environ["MINARI_DATASETS_PATH"] = old


def _move_into(staging: Path, root: Path, dataset_id: str) -> None:
    """Move a dataset written under ``staging`` to ``root`` in one rename, adding the
    namespace metadata files of its namespaces that ``root`` lacks."""
    parts = dataset_id.split("/")
    for depth in range(1, len(parts)):
        metadata = Path(*parts[:depth]) / "namespace_metadata.json"
        if (staging / metadata).exists() and not (root / metadata).exists():
            (root / metadata).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(staging / metadata, root / metadata)
    (root / dataset_id).parent.mkdir(parents=True, exist_ok=True)
    os.rename(staging / dataset_id, root / dataset_id)


def export_minari(env_id: str, *, dataset_id: str | None = None, datasets_path: Path | None = None,
                  n_demos: int | None = None, demo_dir: Path | None = None) -> minari.MinariDataset:
    """Write a task's frozen demos as a Minari dataset.

    Args:
        env_id: an ifo-bench id (a pixel id exports the re-rendered frames).
        dataset_id: the dataset's id (default: ``ifo_bench/<task>[-pixels]/expert-v0``).
        datasets_path: Minari's datasets folder (default: ``MINARI_DATASETS_PATH`` or
            ``~/.minari/datasets``).
        n_demos: the first ``n_demos`` demos (default: all).
        demo_dir: the demo folder (default: the package's, verified as by
            :func:`ifo_bench.load_demos`).

    Returns:
        The written :class:`minari.MinariDataset`.

    Raises:
        ImportError: the ``minari`` extra is not installed.
        ValueError: the dataset id exists already (it is not overwritten: delete it or pass
            another ``dataset_id``), or ``n_demos`` is out of range.
    """
    try:
        import minari
        from minari.data_collector import EpisodeBuffer
    except ImportError:
        raise ImportError('the Minari export needs the minari extra: pip install "ifo-bench[minari]"') from None

    task = task_of(env_id)
    manifest = read_manifest(task, demo_dir)
    random_return, expert_return = reference_returns(env_id)
    episodes = []
    for i, demo in enumerate(load_demos(env_id, n_demos, with_actions=True, directory=demo_dir)):
        assert demo.rewards is not None  # load_demos gives the shipped rewards (only an agent's copy lacks them)
        episodes.append(EpisodeBuffer(
            id=i, seed=demo.seed, observations=demo.observations, actions=demo.actions,
            rewards=demo.rewards.tolist(),
            terminations=[False] * (len(demo) - 1) + [demo.terminated],
            truncations=[False] * (len(demo) - 1) + [demo.truncated],
        ))
    dataset_id = dataset_id or default_dataset_id(env_id)
    root = Path(datasets_path).resolve() if datasets_path else minari.storage.get_dataset_path().resolve()
    if (root / dataset_id).exists():
        raise ValueError(
            f"a Minari dataset {dataset_id} exists already in {root}; delete it or pass another dataset id"
        )
    root.mkdir(parents=True, exist_ok=True)
    # Written in a staging folder and renamed into place: a killed export leaves no half dataset.
    staging = Path(tempfile.mkdtemp(prefix=".ifo-bench-export-", dir=root))
    try:
        with _datasets_root(staging), warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="`author_email` is set to None")
            minari.create_dataset_from_buffers(
                dataset_id=dataset_id,
                buffer=episodes,
                env=env_id,
                eval_env=env_id,
                algorithm_name=f"ifo-bench frozen expert (sha256 {manifest['expert']['sha256'][:16]})",
                author="ifo-bench",
                code_permalink=f"ifo-bench demos regenerate: {manifest['command']}",
                ref_min_score=random_return,
                ref_max_score=expert_return,
                description=(
                    f"The {len(episodes)} frozen expert demonstrations of {env_id} shipped with ifo-bench "
                    f"{__version__} (reset seeds {episodes[0].seed}-{episodes[-1].seed}). State-only imitation "
                    "methods must not read the actions; ref_min_score / ref_max_score are the frozen random and "
                    "expert returns of ifo_bench.normalized_score."
                ),
                requirements=[f"ifo-bench=={__version__}"],
                jpeg_encoding=False,  # lossless, so that pixel observations stay byte-identical
            )
        _move_into(staging, root, dataset_id)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    with _datasets_root(root):
        return minari.load_dataset(dataset_id)
