"""Checking regenerated demos against the shipped ones, exactly where exact is possible.

The frozen expert is a float32 MLP, and torch picks its matrix and ``tanh`` kernels by CPU
(AVX-512 on one machine, AVX2 on another): the same expert on the same state gives actions
that differ in the last bits (~1e-7) between CPU kinds. On the pendulums that stays at
that level over a whole episode; on Hopper and Walker2D contact chaos amplifies it to
order 1 within a few hundred steps. So a regenerated file can equal the shipped one byte
for byte only on a CPU whose kernels match those of the machine that made it, and the
comparison has two tiers:

``exact``
    The expert, run step by step on the shipped observations, reproduces every shipped
    action bit for bit: this CPU computes the expert as the one that made the file did, so
    the regenerated episodes must equal the shipped ones byte for byte.
``tolerance``
    Otherwise, two checks that hold across CPUs and still refuse a demo that the frozen
    expert did not make: (1) on every step of every compared episode, the expert's action on
    the shipped observation is within :data:`ACTION_ATOL` of the shipped action (a CPU's
    rounding gives at most ~1.2e-6; an expert whose weights are perturbed by 1e-4 of
    themselves gives 1.1e-5 on the double pendulum's linear policy and 3e-4 to 5e-4 on the
    others); (2) the regenerated episode's first :data:`PREFIX_STEPS` steps, before chaos
    amplifies the rounding, match the shipped observations and rewards within
    :data:`PREFIX_ATOL` (the earliest of the 200 shipped episodes to pass 1e-4 on an AVX2
    CPU does so at step 14, on Walker2D).

The tolerances were measured on an AMD EPYC (AVX2) against the shipped files (made on
another CPU kind); ``docs/experts-and-demos.md`` gives the numbers.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ifo_bench.demos import ARRAYS, episode_slices, verify_task
from ifo_bench.envs.registration import get_env_id

#: Largest difference, on any step, between the expert's action on a shipped observation
#: and the shipped action that still counts as rounding of another CPU's kernels.
ACTION_ATOL = 4e-6
#: Steps at the start of each episode whose observations and rewards are compared.
PREFIX_STEPS = 10
#: Largest difference of an observation or reward over those steps.
PREFIX_ATOL = 1e-4


@dataclass(frozen=True)
class Comparison:
    """The outcome of comparing regenerated demos with a reference file."""

    same: bool
    exact: bool  # the tier: byte for byte (this CPU computes the expert bit for bit) or within tolerance
    message: str


def expert_action_gap(task: str, arrays: dict[str, np.ndarray], n_episodes: int) -> float:
    """The largest difference between the frozen expert's action, computed one step at a
    time as the demos were recorded, and the stored action, over the first ``n_episodes``
    episodes of ``arrays`` (0.0: bit for bit)."""
    from ifo_bench.experts import load_expert

    expert = load_expert(get_env_id(task))
    gap = 0.0
    for e, obs_slice, step_slice in episode_slices(arrays):
        if e >= n_episodes:
            break
        observations = arrays["observations"][obs_slice][:-1]
        stored = arrays["actions"][step_slice]
        for obs, action in zip(observations, stored, strict=True):
            computed = np.asarray(expert(obs), dtype=np.float32)
            gap = max(gap, float(np.abs(computed - action).max()))
    return gap


def _prefix_gap(new: dict[str, np.ndarray], reference: dict[str, np.ndarray], n_episodes: int) -> float:
    """The largest observation or reward difference over each episode's first steps."""
    gap = 0.0
    # strict=False: a short regeneration has fewer episodes than the shipped demos
    for (e, new_obs, new_steps), (_, ref_obs, ref_steps) in zip(
        episode_slices(new), episode_slices(reference), strict=False
    ):
        if e >= n_episodes:
            break
        for key, new_slice, ref_slice, rows in (("observations", new_obs, ref_obs, PREFIX_STEPS + 1),
                                                ("rewards", new_steps, ref_steps, PREFIX_STEPS)):
            a, b = new[key][new_slice][:rows], reference[key][ref_slice][:rows]
            if len(a) != len(b):
                return float("inf")
            gap = max(gap, float(np.abs(a.astype(np.float64) - b).max(initial=0.0)))
    return gap


def compare_demos(task: str, new_dir: Path, reference_dir: Path | None = None) -> Comparison:
    """Compare the demos in ``new_dir`` (regenerated here) with those of ``reference_dir``
    (default: the shipped ones), in the exact tier where this CPU computes the expert bit for
    bit as the reference's machine did and in the tolerance tier otherwise (module doc)."""
    from ifo_bench.demos import read_manifest

    new, reference = verify_task(task, new_dir), verify_task(task, reference_dir)
    n = len(new["episode_lengths"])
    full = n == len(reference["episode_lengths"])
    action_gap = expert_action_gap(task, reference, n)
    what = f"{task}, {'the whole file' if full else f'the first {n} episode' + ('s' if n > 1 else '')}"
    if action_gap == 0.0:
        if full:
            ((_, new_hash),), ((_, ref_hash),) = (
                read_manifest(task, d)["files"].items() for d in (new_dir, reference_dir)
            )
            same = new_hash == ref_hash
            detail = f"sha256 {new_hash} {'==' if same else '!='} {ref_hash}"
        else:
            # Every array is episodes concatenated, so the first episodes are a prefix.
            same = all(np.array_equal(new[key], reference[key][: len(new[key])]) for key in ARRAYS)
            detail = "every array compared"
        verdict = "identical to" if same else "DIFFERENT from"
        return Comparison(same, True, f"{what}: {verdict} the reference byte for byte ({detail}; this CPU computes "
                                      f"the expert bit for bit as the machine that made it)")
    prefix_gap = _prefix_gap(new, reference, n)
    same = action_gap <= ACTION_ATOL and prefix_gap <= PREFIX_ATOL
    verdict = "within" if same else "OUTSIDE"
    return Comparison(same, False, (
        f"{what}: {verdict} the cross-CPU tolerance of the reference (this CPU's float kernels differ from those of "
        f"the machine that made it: the expert's actions on its states differ by up to {action_gap:.1e}, limit "
        f"{ACTION_ATOL:.0e}; the first {PREFIX_STEPS} steps' observations and rewards by up to {prefix_gap:.1e}, "
        f"limit {PREFIX_ATOL:.0e})"
        + ("" if same else "; a demo that the frozen expert did not make, or a changed env, gives this")
    ))
