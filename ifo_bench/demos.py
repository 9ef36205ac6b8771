"""Frozen state-only demonstrations: loading, verifying and regenerating them.

Per task, ``ifo_bench/data/demos/<task>.npz`` holds the expert's episodes concatenated
(arrays below) and ``<task>.json`` its manifest: seeds, lengths, returns, the expert's
hash, the command that made the file, package versions and the file's sha256.

=================  ====================  ===========================================
array              shape                 meaning
=================  ====================  ===========================================
``episode_lengths``  (E,)                number of steps ``T_e`` of each episode
``observations``   (Σ(T_e+1), obs_dim)   low-dim observations, reset one included
``sim_states``     (Σ(T_e+1), 7 + n)     simulator positions, for re-rendering pixels
``actions``        (ΣT_e, act_dim)       expert actions (GAIL only, by opt-in)
``rewards``        (ΣT_e,)               rewards
``terminated``     (ΣT_e,)               Gymnasium's terminated flag
``truncated``      (ΣT_e,)               Gymnasium's truncated flag
=================  ====================  ===========================================
"""

from __future__ import annotations

import json
import platform
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, cast

import gymnasium as gym
import numpy as np

from ifo_bench.envs.registration import TASKS, get_env_id, obs_type_of, task_of
from ifo_bench.fileio import sha256_of

if TYPE_CHECKING:
    from ifo_bench.envs.bullet_env import BulletEnv

DEMO_DIR = Path(str(resources.files("ifo_bench"))) / "data" / "demos"
DEMO_SEED_BASE = 10_000  # episode i of every task's demos is reset with seed DEMO_SEED_BASE + i
N_DEMOS = 50
FORMAT_VERSION = 1
ARRAYS = ("episode_lengths", "observations", "sim_states", "actions", "rewards", "terminated", "truncated")


class DemoIntegrityError(RuntimeError):
    """A demo file is missing, truncated or not the file that was shipped."""


@dataclass(frozen=True)
class Trajectory:
    """One demonstration: ``observations`` has one row more than it has steps.

    ``actions`` is ``None`` unless loaded with ``with_actions=True`` (GAIL's opt-in);
    ``rewards`` is ``None`` in the demos an agent is given (they carry no reward).
    """

    seed: int
    observations: np.ndarray
    rewards: np.ndarray | None
    terminated: bool
    truncated: bool
    actions: np.ndarray | None = None

    @property
    def episode_return(self) -> float:
        if self.rewards is None:
            raise ValueError("these demos carry no rewards (an agent's demos never do)")
        return float(self.rewards.sum())

    def __len__(self) -> int:
        return len(self.observations) - 1


def _restore_hint(task: str) -> str:
    return (
        f"restore it by reinstalling ifo-bench (pip install --force-reinstall ifo-bench, or git checkout "
        f"ifo_bench/data/demos in a clone), or rebuild it with: ifo-bench demos regenerate --tasks {task} --write"
    )


def _dir(directory: Path | None) -> Path:
    """The demo folder: ``directory`` if given, else the package's (looked up at call time)."""
    return Path(directory) if directory is not None else DEMO_DIR


def manifest_path(task: str, directory: Path | None = None) -> Path:
    """Where a task's demo manifest is (in ``directory``, default the package's demos)."""
    return _dir(directory) / f"{task}.json"


#: What a manifest must hold, and of which JSON type.
MANIFEST_KEYS = {"format_version": int, "task": str, "env_id": str, "episodes": int, "seeds": list, "lengths": list,
                 "returns": list, "expert": dict, "command": str, "versions": dict, "files": dict}


def read_manifest(task: str, directory: Path | None = None) -> dict:
    """A task's demo manifest, checked for its keys and their JSON types (a
    :class:`DemoIntegrityError` naming the key otherwise)."""
    path = manifest_path(task, directory)
    if not path.exists():
        raise DemoIntegrityError(f"demo manifest {path} is missing; {_restore_hint(task)}")
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DemoIntegrityError(
            f"demo manifest {path} is not valid UTF-8 JSON ({exc}); {_restore_hint(task)}"
        ) from None
    if not isinstance(manifest, dict):
        raise DemoIntegrityError(f"demo manifest {path} is a JSON {type(manifest).__name__}, not an object; "
                                 f"{_restore_hint(task)}")
    for key, kind in MANIFEST_KEYS.items():
        if not isinstance(manifest.get(key), kind):
            found = "missing" if key not in manifest else f"a {type(manifest[key]).__name__}"
            raise DemoIntegrityError(f"demo manifest {path}: key {key!r} should be a {kind.__name__}, is {found}; "
                                     f"{_restore_hint(task)}")
    if len(manifest["files"]) != 1 or not all(isinstance(v, str) for v in manifest["files"].values()):
        raise DemoIntegrityError(
            f"demo manifest {path}: 'files' should name one file and its sha256; {_restore_hint(task)}"
        )
    if not isinstance(manifest["expert"].get("sha256"), str):
        raise DemoIntegrityError(f"demo manifest {path}: 'expert' lacks its 'sha256'; {_restore_hint(task)}")
    if (manifest["task"], manifest["env_id"]) != (task, get_env_id(task)):
        raise DemoIntegrityError(f"demo manifest {path} is {manifest['task']}'s ({manifest['env_id']}), not {task}'s "
                                 f"(swapped or copied files?); {_restore_hint(task)}")
    return manifest


def verify_task(task: str, directory: Path | None = None) -> dict[str, np.ndarray]:
    """Check a task's demo file against its manifest and return its arrays.

    Raises :class:`DemoIntegrityError` naming the file, the expected and the actual hash
    (or what else is wrong) and how to restore it.
    """
    manifest = read_manifest(task, directory)
    (name, expected), = manifest["files"].items()
    path = _dir(directory) / name
    if not path.exists():
        raise DemoIntegrityError(f"demo file {path} is missing (expected sha256 {expected}); {_restore_hint(task)}")
    actual = sha256_of(path)
    if actual != expected:
        raise DemoIntegrityError(
            f"demo file {path} is corrupt or was modified: expected sha256 {expected}, got {actual}; "
            f"{_restore_hint(task)}"
        )
    with np.load(path, allow_pickle=False) as data:
        arrays = {key: data[key] for key in ARRAYS}
    lengths = arrays["episode_lengths"]
    steps, episodes = int(lengths.sum()), len(lengths)
    returns = np.add.reduceat(arrays["rewards"], np.r_[0, np.cumsum(lengths)[:-1]]) if len(lengths) else np.zeros(0)
    problems = []
    if lengths.tolist() != manifest["lengths"] or episodes != manifest["episodes"]:
        problems.append("episode count or lengths differ")
    elif not np.allclose(returns, manifest["returns"], rtol=0, atol=1e-6):
        problems.append("returns differ")
    for name in ("observations", "sim_states"):  # one row per step plus each episode's reset
        if len(arrays[name]) != steps + episodes:
            problems.append(f"{name} has {len(arrays[name])} rows, the lengths need {steps + episodes}")
    for name in ("actions", "rewards", "terminated", "truncated"):
        if len(arrays[name]) != steps:
            problems.append(f"{name} has {len(arrays[name])} rows, the lengths need {steps}")
    if manifest["seeds"] != [DEMO_SEED_BASE + i for i in range(manifest["episodes"])]:
        problems.append(
            f"its seeds are not the demo seeds {DEMO_SEED_BASE}-{DEMO_SEED_BASE + manifest['episodes'] - 1}"
        )
    if problems:
        raise DemoIntegrityError(
            f"demo manifest {manifest_path(task, directory)} does not describe {path}: {'; '.join(problems)}; "
            f"{_restore_hint(task)}"
        )
    return arrays


def episode_slices(arrays: dict[str, np.ndarray]) -> Iterator[tuple[int, slice, slice]]:
    """Yield ``(e, obs_slice, step_slice)`` for each episode of a demo file's arrays."""
    obs_start = step_start = 0
    for e, length in enumerate(arrays["episode_lengths"]):
        yield e, slice(obs_start, obs_start + length + 1), slice(step_start, step_start + length)
        obs_start += length + 1
        step_start += length


def stack_frames(frames: np.ndarray, k: int) -> np.ndarray:
    """``(T+1, H, W)`` frames -> ``(T+1, k, H, W)`` stacks of the last ``k``, newest last,
    padded with the first frame: exactly the pixel env's observations."""
    padded = np.concatenate([np.repeat(frames[:1], k - 1, axis=0), frames])
    return np.stack([padded[i : i + len(frames)] for i in range(k)], axis=1)


def load_demos(env_id: str, n_demos: int | None = None, *, with_actions: bool = False,
               directory: Path | None = None, n: int | None = None) -> list[Trajectory]:
    """The first ``n_demos`` frozen expert demonstrations of a task, state-only.

    A pixel id gives the same episodes with observations re-rendered from the stored
    simulator states as frame stacks, identical to what the pixel env shows.

    Args:
        env_id: an ifo-bench id, e.g. ``"IfO/Hopper-v0"`` or ``"IfO/Hopper-pixels-v0"``.
        n_demos: how many demonstrations, from the first (default: all 50).
        with_actions: also return the expert's actions; only agents that the paper gives
            actions (GAIL) may ask for them.
        directory: a folder of demo files to read instead of the shipped ones.
        n: the old name of ``n_demos``, deprecated (it goes in the next release).

    Returns:
        ``n_demos`` trajectories; each has ``observations`` of shape ``(T+1, obs_dim)`` (pixels:
        ``(T+1, 4, 64, 64)`` ``uint8``), ``rewards`` ``(T,)`` and, with actions,
        ``actions`` ``(T, action_dim)``.

    Raises:
        ValueError: an id that is not ifo-bench's, or ``n_demos`` outside 1..50.
        TypeError: both ``n_demos`` and ``n``.
        DemoIntegrityError: a demo file that is missing, corrupt or does not match its
            manifest; the message says how to restore it.
    """
    if n is not None:
        if n_demos is not None:
            raise TypeError("load_demos() takes n_demos; n is its old name: give one")
        warnings.warn("load_demos(n=) is deprecated and goes in the next release; use n_demos=", DeprecationWarning,
                      stacklevel=2)
        n_demos = n
    task = task_of(env_id)
    manifest = read_manifest(task, directory)
    arrays = verify_task(task, directory)
    available = len(arrays["episode_lengths"])
    if n_demos is None:
        n_demos = available
    if not 1 <= n_demos <= available:
        raise ValueError(f"{env_id} has {available} demonstrations; asked for n_demos={n_demos}")
    renderer: BulletEnv | None = None
    if obs_type_of(env_id) == "pixels":
        renderer = cast("BulletEnv", gym.make(env_id).unwrapped)
    trajectories = []
    for e, obs_slice, step_slice in episode_slices(arrays):
        if e >= n_demos:
            break
        if renderer is None:
            observations = arrays["observations"][obs_slice]
        else:
            frames = np.stack([renderer.render_sim_state(s) for s in arrays["sim_states"][obs_slice]])
            observations = stack_frames(frames, renderer.frame_stack)
        trajectories.append(
            Trajectory(
                seed=int(manifest["seeds"][e]),
                observations=observations,
                rewards=arrays["rewards"][step_slice],
                terminated=bool(arrays["terminated"][step_slice][-1]),
                truncated=bool(arrays["truncated"][step_slice][-1]),
                actions=arrays["actions"][step_slice] if with_actions else None,
            )
        )
    if renderer is not None:
        renderer.close()
    return trajectories


def cpu_kind() -> dict[str, str]:
    """What decides the expert's float rounding on this machine: the CPU's vendor and model
    and the instruction set torch's kernels use (e.g. ``AVX2``, ``AVX512``)."""
    import torch

    fields: dict[str, str] = {}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            if key.strip() in ("vendor_id", "model name"):
                fields.setdefault(key.strip(), value.strip())
    except OSError:
        pass
    return {"vendor": fields.get("vendor_id", platform.processor()), "model": fields.get("model name", ""),
            "torch_cpu_capability": torch.backends.cpu.get_cpu_capability()}


def cpu_kind_label() -> str:
    """:func:`cpu_kind` in one line, ``MODEL (CAPABILITY)``, e.g. ``AMD EPYC (AVX512)``: what
    a run records of the CPU it ran on, in its snapshots and its row's ``machine``. The model
    name alone is not enough: a VM may name processors whose kernels round differently (a Zen
    3 with AVX2, a Zen 5 with AVX-512) ``AMD EPYC`` alike, and a training run repeats bit for
    bit only under the same kernels."""
    kind = cpu_kind()
    model = " ".join((kind["model"] or kind["vendor"]).replace(",", " ").split()) or "unknown CPU"
    return f"{model} ({kind['torch_cpu_capability']})"


def available_tasks(directory: Path | None = None) -> list[str]:
    """The tasks whose demos are shipped (a manifest exists), in :data:`TASKS` order."""
    return [task for task in TASKS if manifest_path(task, directory).exists()]
