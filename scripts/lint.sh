#!/usr/bin/env bash
# The code checks CI runs (.ci/run) and a contributor runs before a commit:
#   ruff check: style and bug patterns on all the code (rules in pyproject.toml's [tool.ruff]);
#   mypy: the types of the two packages, ifo_bench and the reference agents (ifo_bench_agents).
# Needs the test extra (pip install -e ".[test]": pinned ruff and mypy).
set -euo pipefail
cd "$(dirname "$0")/.."
ruff check .
# agents/ installs as ifo_bench_agents (package-dir); mypy finds it under that name through
# this link (pyproject.toml's [tool.mypy] mypy_path), since it cannot follow the editable install.
mkdir -p build/typecheck
ln -sfn ../../agents build/typecheck/ifo_bench_agents
mypy -p ifo_bench -p ifo_bench_agents
