"""The benchmarks on pytest-benchmark: ``pytest benchmarks/ --benchmark-only``.

Each benchmark group has one baseline measured in the same run (the original PyBullet env's
stepping, raw env stepping, a plain pandas read of the board: ``extra_info["baseline"]``), and
each member says how much work one call does (``extra_info["units"]``: env steps, rows). After
pytest-benchmark's own tables, the summary gives each member's rate (units per second, from the
median time) and its ratio to its group's baseline rate; saved results (``--benchmark-json``,
``--benchmark-autosave``) carry both in ``extra_info``. Sizes are options (below), so a quick
look and a careful measurement are the same command.
"""

from __future__ import annotations

import pytest


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("ifo-bench benchmarks")
    group.addoption("--env-steps", type=int, default=2000, help="env steps per timed call of a low-dim env")
    group.addoption("--pixel-steps", type=int, default=400, help="env steps per timed call of a pixel env")
    group.addoption("--env-rounds", type=int, default=5, help="timed calls per env (the median is reported)")
    group.addoption("--agent-task", default="Hopper", help="task of the training-throughput benchmark")
    group.addoption("--agent-obs", default="state", choices=["state", "pixels"])
    group.addoption("--agent-steps", type=int, default=8192, help="env steps of each training run")
    group.addoption("--agent-rounds", type=int, default=1, help="training runs per agent")
    group.addoption("--board-agents", type=int, default=30, help="copies of the record in the large board")


@pytest.fixture(scope="session", autouse=True)
def one_core() -> None:
    """Every benchmark on one core, as in docs/speed.md (the baselines' and ours alike)."""
    from env_speed import pin_to_one_core  # benchmarks/ is on sys.path, as for the benchmark modules

    pin_to_one_core()


def rates(benchmarks: list) -> dict[str, tuple[float, float | None]]:
    """``fullname -> (units per second, ratio to the group's baseline rate or None)``."""
    out: dict[str, tuple[float, float | None]] = {}
    baselines = {b.group: b for b in benchmarks if b.extra_info.get("baseline") and b.stats}
    for bench in benchmarks:
        if not bench.stats or "units" not in bench.extra_info:
            continue
        rate = bench.extra_info["units"] / bench.stats.median
        base = baselines.get(bench.group)
        ratio = rate / (base.extra_info["units"] / base.stats.median) if base is not None else None
        out[bench.fullname] = (rate, ratio)
    return out


def _session_benchmarks(config: pytest.Config) -> list:
    session = getattr(config, "_benchmarksession", None)
    return list(session.benchmarks) if session is not None else []


def pytest_benchmark_update_json(config: pytest.Config, benchmarks: list, output_json: dict) -> None:
    found = rates(_session_benchmarks(config))
    for entry in output_json.get("benchmarks", []):
        if entry["fullname"] in found:
            rate, ratio = found[entry["fullname"]]
            entry["extra_info"].update(rate_per_s=rate, ratio_to_baseline=ratio)


@pytest.hookimpl(trylast=True)  # after pytest-benchmark's own tables
def pytest_terminal_summary(terminalreporter, config: pytest.Config) -> None:
    benchmarks = _session_benchmarks(config)
    found = rates(benchmarks)
    if not found:
        return
    write = terminalreporter.write_line
    terminalreporter.section("rates against each group's baseline (median time)")
    for group in dict.fromkeys(b.group for b in benchmarks):
        write(f"{group}:")
        for bench in (b for b in benchmarks if b.group == group and b.fullname in found):
            rate, ratio = found[bench.fullname]
            unit = bench.extra_info.get("unit", "units")
            shown = "baseline" if bench.extra_info.get("baseline") else (f"{ratio:.3g}x" if ratio else "no baseline")
            write(f"  {bench.name:<55} {rate:>12,.0f} {unit}/s  {shown}")
