"""The frozen experts: one small MLP policy per task, loadable with torch alone.

Each ``ifo_bench/data/experts/<task>.pt`` holds the observation-normalization statistics
and the layers of a deterministic policy trained once on the task's low-dimensional env by
``scripts/train_expert.py`` (PPO) and exported by ``scripts/export_expert.py``.
"""

from __future__ import annotations

import hashlib
from importlib import resources
from pathlib import Path

import numpy as np
import torch
from torch import nn

from ifo_bench.demos import read_manifest
from ifo_bench.envs.registration import task_of

_ACTIVATIONS = {"relu": nn.ReLU, "tanh": nn.Tanh}
EXPERT_DIR = Path(str(resources.files("ifo_bench"))) / "data" / "experts"


class ExpertPolicy(nn.Module):
    """``obs -> action``: normalize the observation, run the MLP (``output_activation`` on its
    last layer: ``"tanh"`` for TD3 actors, none for PPO/ARS), clip to [-1, 1].

    Call it with one observation or a batch, as a numpy array (returns numpy, float32) or
    a tensor (returns a tensor). It acts on the low-dimensional state: in a pixel env, pass
    ``info["state"]``.
    """

    obs_mean: torch.Tensor
    obs_std: torch.Tensor

    def __init__(self, obs_mean, obs_var, clip_obs: float, epsilon: float, sizes: list[int], activation: str,
                 output_activation: str | None = None):
        super().__init__()
        self.register_buffer("obs_mean", torch.as_tensor(obs_mean, dtype=torch.float64))
        self.register_buffer("obs_std", torch.sqrt(torch.as_tensor(obs_var, dtype=torch.float64) + epsilon))
        self.clip_obs = clip_obs
        layers: list[nn.Module] = []
        for i, (n_in, n_out) in enumerate(zip(sizes[:-1], sizes[1:], strict=True)):
            layers.append(nn.Linear(n_in, n_out))
            if i < len(sizes) - 2:
                layers.append(_ACTIVATIONS[activation]())
        if output_activation is not None:
            layers.append(_ACTIVATIONS[output_activation]())
        self.net = nn.Sequential(*layers)

    @torch.no_grad()
    def forward(self, obs):
        as_numpy = not isinstance(obs, torch.Tensor)
        x = torch.as_tensor(np.asarray(obs) if as_numpy else obs, dtype=torch.float64)
        x = torch.clamp((x - self.obs_mean) / self.obs_std, -self.clip_obs, self.clip_obs)
        action = torch.clamp(self.net(x.to(torch.float32)), -1.0, 1.0)
        return action.numpy() if as_numpy else action


def expert_path(env_id: str) -> Path:
    """The frozen expert file of an id's task (``ifo_bench/data/experts/<task>.pt``)."""
    return EXPERT_DIR / f"{task_of(env_id)}.pt"


def expert_sha256(env_id: str) -> str:
    """The hash that identifies a frozen expert (recorded in every demo manifest)."""
    return hashlib.sha256(expert_path(env_id).read_bytes()).hexdigest()


class ExpertIntegrityError(RuntimeError):
    """A frozen expert file that is not the one the task's demos were recorded with."""


def verify_expert(env_id: str) -> None:
    """Check the expert file against the sha256 that the task's demo manifest records
    (the demos and the expert references came from exactly that file)."""
    task = task_of(env_id)
    expected = read_manifest(task)["expert"]["sha256"]
    actual = expert_sha256(env_id)
    if actual != expected:
        raise ExpertIntegrityError(
            f"expert file {expert_path(env_id)} is corrupt or was modified: expected sha256 {expected} (from the "
            f"demo manifest), got {actual}; restore it with: git checkout -- ifo_bench/data/experts/{task}.pt "
            f"(or reinstall ifo-bench). If you exported a new expert on purpose, record its demos first: "
            f"ifo-bench demos regenerate --tasks {task} --write"
        )


def load_expert(env_id: str, *, verify: bool = True) -> ExpertPolicy:
    """The frozen expert of a task, after checking its file against the demo manifest.

    Args:
        env_id: an ifo-bench id; a pixel id gives its task's (low-dim) expert.
        verify: check the file's sha256 (:func:`verify_expert`); ``False`` only for the
            steps that make a new expert's manifest (exporting it, recording its demos).

    Returns:
        A deterministic torch policy; call it on a low-dim observation ``(obs_dim,)`` to get
        an action ``(action_dim,)`` (``numpy`` in, ``numpy`` out).

    Raises:
        FileNotFoundError: no expert file for the task (the message says how to make one).
        ExpertIntegrityError: the file does not match the manifest's sha256.
    """
    path = expert_path(env_id)
    if not path.exists():
        raise FileNotFoundError(
            f"no frozen expert for {task_of(env_id)} at {path}; reinstall ifo-bench, or train and export "
            f"one: python scripts/train_expert.py --task {task_of(env_id)} && "
            f"python scripts/export_expert.py --task {task_of(env_id)}"
        )
    if verify:
        verify_expert(env_id)
    blob = torch.load(path, map_location="cpu", weights_only=True)
    policy = ExpertPolicy(
        blob["obs_mean"], blob["obs_var"], blob["clip_obs"], blob["epsilon"], blob["sizes"], blob["activation"],
        blob.get("output_activation"),
    )
    policy.net.load_state_dict(blob["layers"])
    return policy.eval()
