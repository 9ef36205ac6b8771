"""Loading an agent's hyperparameters for a task from ``configs/<Task>.toml``.

Each task's file holds every hyperparameter of every reference agent, in sections:
``[rl]`` (the shared policy-optimization core), ``[adversarial]`` (the discriminator of
GAIfO and GAIL), ``[bco]`` and ``[tcn]``; ``[pixels.<section>]``: the options the task's
pixel variant sets over those sections (the paper's CNNs replace the MLPs there);
``[state.<section>]``: the options only its low-dim variant sets (values tuned on the
low-dim task alone, which the pixel runs do not take); and ``[variants.<name>]``: named
sets of options that an agent variant (e.g. ``gaifo-ppo``) applies over those sections.
Comments there say where the values come from.
"""

from __future__ import annotations

import copy
import dataclasses
import tomllib
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, TypeVar

CONFIG_DIR = Path(__file__).parent / "configs"
T = TypeVar("T")
OBS_TYPES = ("state", "pixels")  # a task's variants; each may set options over the shared sections
_OVERRIDES: dict[str, dict[str, Any]] = {}  # section -> {key: value}, set only by ``overridden``


@contextmanager
def overridden(options: dict[str, dict[str, Any]]) -> Iterator[None]:
    """Within the block, every task's config has ``options`` (``{section: {key: value}}``)
    over its file's values: how tuning runs (``scripts/tune.py``) try settings without
    editing the shipped files. Unknown sections or keys fail when the section is built."""
    global _OVERRIDES
    previous, _OVERRIDES = _OVERRIDES, copy.deepcopy(options)
    try:
        yield
    finally:
        _OVERRIDES = previous


def task_config(task: str, obs_type: str = "state") -> dict[str, Any]:
    """The whole config of ``task``, for its low-dim (``"state"``) or pixel variant: the
    file's shared sections with its ``[state.<section>]`` or ``[pixels.<section>]`` options
    over them."""
    if obs_type not in OBS_TYPES:
        raise ValueError(f"obs_type must be 'state' or 'pixels', not {obs_type!r}")
    path = CONFIG_DIR / f"{task}.toml"
    if not path.exists():
        known = ", ".join(sorted(p.stem for p in CONFIG_DIR.glob("*.toml")))
        raise FileNotFoundError(f"no agent config for task {task!r} ({path}); configured tasks: {known}")
    with path.open("rb") as handle:
        config = tomllib.load(handle)
    per_obs_type = {table: config.pop(table, None) for table in OBS_TYPES}
    for table, options in per_obs_type.items():  # both checked, so that a typo fails whichever is built
        for name in options or {}:
            if name not in config:
                raise ValueError(f"{path}: [{table}.{name}] names no section of the file; sections: {sorted(config)}")
    if obs_type == "pixels" and per_obs_type["pixels"] is None:
        raise ValueError(f"{path} has no [pixels.*] sections: the reference agents have no settings for "
                         f"IfO/{task}-pixels-v0")
    for name, options in (per_obs_type[obs_type] or {}).items():
        config[name] = {**config[name], **options}
    for name, options in _OVERRIDES.items():
        if name not in config:
            raise ValueError(f"override of unknown config section [{name}]; sections: {sorted(config)}")
        config[name] = {**config[name], **options}
    return config


def run_settings(env_id: str, sections: tuple[str, ...], variant: str | None = None) -> dict[str, dict[str, Any]]:
    """The settings a run on ``env_id`` takes from its task's config: each of ``sections``
    with the pixel options (on a pixel task), the options of ``[variants.<variant>]`` and any
    tuning overrides over it, as :func:`section` builds them (:func:`section_values`).
    ifo-bench records their hash with each row, so that a change to one task's settings
    re-runs that task's rows only."""
    from ifo_bench.envs.registration import obs_type_of, task_of

    config = task_config(task_of(env_id), obs_type_of(env_id))
    return {name: section_values(config, name, variant) for name in sections}


class Configured:
    """An agent whose settings are its task's config ``sections`` (with ``variant``'s options):
    it reports them to ifo-bench (:meth:`settings`)."""

    sections: tuple[str, ...] = ()
    variant: str | None = None

    def settings(self, env_id: str) -> dict[str, dict[str, Any]]:
        """What this agent's run on ``env_id`` is configured with (:func:`run_settings`)."""
        return run_settings(env_id, self.sections, self.variant)


def section_values(config: dict[str, Any], name: str, variant: str | None = None) -> dict[str, Any]:
    """``config[name]`` with the options of ``[variants.<variant>]`` over it: what
    :func:`section` builds its dataclass from and :func:`run_settings` reports."""
    options = {}
    if variant is not None:
        variants = config.get("variants", {})
        if variant not in variants:
            raise ValueError(f"no [variants.{variant}] in this task's config; variants: {sorted(variants)}")
        options = variants[variant].get(name, {})
    return {**config.get(name, {}), **options}


def section(config: dict[str, Any], name: str, cls: type[T], variant: str | None = None, **overrides: Any) -> T:
    """Build the dataclass ``cls`` from ``config[name]``, with the options of
    ``[variants.<variant>]`` and then ``overrides`` over it; unknown or missing keys are errors."""
    values = {**section_values(config, name, variant), **overrides}
    fields = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]  # cls: a dataclass (section_of's)
    unknown = sorted(set(values) - fields)
    if unknown:
        raise ValueError(f"config section [{name}] has unknown keys {unknown}; {cls.__name__} takes {sorted(fields)}")
    return cls(**values)
