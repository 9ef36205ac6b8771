"""One short replay of an agent on a task, in whatever checkout's code is imported: what
``ifo-bench replay-check`` (:mod:`ifo_bench.replay`) runs in each of two checkouts and
compares. It is run as a file (``runpy``) with the checkout as the working directory, so it
imports nothing of ifo-bench but what every commit since the process boundary has
(``evaluate.run_one``, ``protocol``, ``snapshot.code_sha256``, ``agent.resolve_agent``).

The replay: 2,048 env steps (the reference agents with short settings over their task's:
1,000-step iterations on 2 envs, one value epoch, short BCO phases and TCN fit, so that every
learned part is updated), then 2 evaluation episodes. It prints one JSON line: the run's
mean return (``repr``: every bit), env steps and status, and the identity its protocol rows
would record (code and settings hashes, from before the short settings are applied), and the
folder of the agent's package (whose data files, ``.toml`` and ``.json``, the caller hashes).
Given an earlier commit's config folder (``EARLIER_CONFIGS``), the reference agents also say
which settings hash this code reads from those files for the task: how a commit whose rows
record no settings hash is compared. Given config options (``OPTIONS``: JSON of
``{section: {key: value}}``, a tuning run's ``--set``), a reference agent replays with them
over its task's files, and its identity is that of a run made with them.

    python -c "import runpy, sys; sys.argv = ['', AGENT, ENV_ID, EARLIER_CONFIGS, OPTIONS]; runpy.run_path(THIS_FILE)"
"""

import dataclasses
import importlib.util
import json
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

REPLAY_STEPS = 2048
SHORT_SETTINGS: dict[str, dict[str, Any]] = {"rl": {"steps_per_iteration": 1000, "n_envs": 2, "value_epochs": 1},
                  "bco": {"pre_demo_steps": 1000, "inverse_epochs": 2, "policy_epochs": 2, "inverse_refit_epochs": 1,
                          "policy_refit_epochs": 1, "alpha": 0.5, "rounds": 2},
                  "tcn": {"training_steps": 50}}


def package_root(module: str) -> str:
    """The folder of the package that defines ``module`` ('' for a module of its own)."""
    spec = importlib.util.find_spec(module.partition(".")[0]) if "." in module else None
    if spec is None or not spec.submodule_search_locations:
        return ""
    return str(Path(next(iter(spec.submodule_search_locations))).resolve())


def settings_from(config_dir: str, agent: Any, env_id: str) -> str:
    """The settings hash that ``agent`` (a reference agent) reports for ``env_id`` when its
    config files are those in ``config_dir`` ('' where this code cannot read them)."""
    from ifo_bench.identity import settings_sha256
    from ifo_bench_agents import config

    kept = config.CONFIG_DIR
    config.CONFIG_DIR = Path(config_dir)
    try:
        return settings_sha256(agent.settings(env_id))
    except (OSError, ValueError, TypeError, KeyError):
        return ""
    finally:
        config.CONFIG_DIR = kept


def main(agent_spec: str, env_id: str, earlier_configs: str = "", options_json: str = "") -> dict:
    import ifo_bench
    from ifo_bench import protocol
    from ifo_bench.agent import resolve_agent
    from ifo_bench.evaluate import run_one
    from ifo_bench.snapshot import code_sha256

    agent = resolve_agent(agent_spec)
    module = type(agent).__module__
    options: dict[str, dict[str, Any]] = json.loads(options_json) if options_json else {}
    if options and not module.startswith("ifo_bench_agents."):
        raise SystemExit(f"config options are the reference agents' task configs; {agent_spec} has none")
    with overridden(options):
        settings = ""
        if callable(getattr(agent, "settings", None)):
            from ifo_bench.identity import settings_sha256  # a checkout whose rows record settings has it

            settings = settings_sha256(getattr(agent, "settings")(env_id))  # noqa: B009 - optional, not in Agent
        identity = {"name": str(agent.name), "version": str(agent.version), "code_sha256": code_sha256(agent),
                    "settings_sha256": settings, "package_root": package_root(module)}
        if earlier_configs and settings and module.startswith("ifo_bench_agents."):
            identity["settings_of_earlier_files"] = settings_from(earlier_configs, agent, env_id)
    for task in protocol.STEP_BUDGETS:
        protocol.STEP_BUDGETS[task] = REPLAY_STEPS
    quick = protocol.PROTOCOLS["quick"]
    short: dict[str, Any] = {"eval_episodes": 2}
    if any(f.name == "pixel_budget_factor" for f in dataclasses.fields(quick)):
        short["pixel_budget_factor"] = 1
    protocol.PROTOCOLS["quick"] = dataclasses.replace(quick, **short)
    if module.startswith("ifo_bench_agents."):
        from ifo_bench_agents import config

        config._OVERRIDES = {section: {**options.get(section, {}), **SHORT_SETTINGS.get(section, {})}
                             for section in {*options, *SHORT_SETTINGS}}
    row = run_one(agent_spec, "quick", env_id, 10, 0)
    return {**identity, "status": row["status"], "mean_return": repr(row["mean_return"]),
            "env_steps": int(row["env_steps"]), "error": str(row.get("error", ""))[:300],
            "git_commit": str(row.get("git_commit", "")),
            "ifo_bench": str(Path(ifo_bench.__file__).resolve().parent),
            "ifo_bench_agents": agents_folder()}


@contextmanager
def overridden(options: dict[str, dict[str, Any]]) -> Iterator[None]:
    """The reference agents' config with ``options`` over its files within the block (nothing
    to do without options: then any agent, and any commit's code, will do)."""
    if not options:
        yield
        return
    from ifo_bench_agents import config

    with config.overridden(options):
        yield


def agents_folder() -> str:
    """Where the imported reference agents' package is ('' where it is not installed)."""
    spec = importlib.util.find_spec("ifo_bench_agents")
    if spec is None or not spec.submodule_search_locations:
        return ""
    return str(Path(next(iter(spec.submodule_search_locations))).resolve())


if __name__ == "__main__":
    print(json.dumps(main(*sys.argv[1:5])), flush=True)
