#!/usr/bin/env bash
# The reference agents' quick-protocol sweep on the low-dim tasks whose experts ship:
#   bash scripts/reference_sweep.sh [extra ifo-bench evaluate options, e.g. --workers 2]
# Resumable: re-running skips finished runs. Results: results/reference-quick.csv (+ .curves/).
# Then: ifo-bench submit results/reference-quick.csv && ifo-bench leaderboard
set -euo pipefail
TASKS=${TASKS:-"InvertedPendulumSwingup InvertedDoublePendulum Walker2D Hopper"}
for agent in ${AGENTS:-bco gaifo gail tcn bco-alpha}; do
  ifo-bench evaluate "$agent" --protocol quick --tasks $TASKS --output results/reference-quick.csv "$@" || true
  # (a later --output in "$@" overrides the default file: argparse keeps the last one)
done
