#!/usr/bin/env bash
# The reference agents' sweep on the low-dim tasks whose experts ship:
#   bash scripts/reference_sweep.sh [extra ifo-bench evaluate options, e.g. --workers 2]
# Defaults: the quick protocol (10 demos, seeds 0-2) -> results/reference-quick.csv (+ .curves/).
# The demo-count sweep of Figure 3 (runs of the full protocol, seeds 0-2):
#   PROTOCOL=full DEMOS="1 5 25" SEEDS="0 1 2" TASKS="InvertedPendulumSwingup InvertedDoublePendulum" \
#     bash scripts/reference_sweep.sh            # -> results/reference-full.csv
# Resumable: re-running skips finished runs. Then: ifo-bench submit <results> && ifo-bench leaderboard
set -euo pipefail
TASKS=${TASKS:-"InvertedPendulumSwingup InvertedDoublePendulum Walker2D Hopper"}
PROTOCOL=${PROTOCOL:-quick}
OUTPUT=${OUTPUT:-results/reference-$PROTOCOL.csv}
selection=()
[[ -n "${DEMOS:-}" ]] && selection+=(--demos $DEMOS)
[[ -n "${SEEDS:-}" ]] && selection+=(--seeds $SEEDS)
for agent in ${AGENTS:-bco gaifo gail tcn bco-alpha}; do
  ifo-bench evaluate "$agent" --protocol "$PROTOCOL" --tasks $TASKS "${selection[@]}" --output "$OUTPUT" "$@" || true
  # (a later --output in "$@" overrides the default file: argparse keeps the last one)
done
