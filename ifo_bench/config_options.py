"""Config options given on a command line as ``SECTION.KEY=VALUE`` (``--set`` of
``scripts/tune.py`` and ``ifo-bench replay-check``): the reference agents' task config with
these values over its file's (``ifo_bench_agents.config.overridden``)."""

from __future__ import annotations

import shlex
import tomllib
from typing import Any


def parse_options(settings: list[str]) -> dict[str, dict[str, Any]]:
    """``["rl.max_kl=0.03", 'rl.returned_policy="tail_average"']`` ->
    ``{"rl": {"max_kl": 0.03, "returned_policy": "tail_average"}}`` (values parsed as TOML).

    Raises:
        ValueError: a setting is not ``SECTION.KEY=VALUE`` or its value is not TOML.
    """
    options: dict[str, dict[str, Any]] = {}
    for setting in settings:
        name, sep, value = setting.partition("=")
        section, dot, key = name.partition(".")
        if not (sep and dot and section and key):
            raise ValueError(f"--set takes SECTION.KEY=VALUE, not {setting!r}")
        try:
            options.setdefault(section, {})[key] = tomllib.loads(f"v = {value}")["v"]
        except tomllib.TOMLDecodeError:
            raise ValueError(f"--set {setting!r}: {value!r} is not a TOML value (strings need quotes)") from None
    return options


def options_arguments(settings: list[str]) -> str:
    """The ``--set`` arguments that give ``settings`` again, quoted for a shell."""
    return " ".join(f"--set {shlex.quote(setting)}" for setting in settings)


def command_line_options(settings: list[str]) -> dict[str, dict[str, Any]]:
    """:func:`parse_options` for a script's ``--set`` arguments: a bad one exits with its message."""
    try:
        return parse_options(settings)
    except ValueError as exc:
        raise SystemExit(str(exc)) from None
