#!/usr/bin/env bash
# Runs every hostile agent of tests/hostile_agents/ through `ifo-bench evaluate` with the code of a checkout, to compare
# what each route gets before and after a change (issue 26):
#   git worktree add --detach ../before COMMIT && (cd ../before && ln -s agents ifo_bench_agents)
#   bash scripts/hostile_routes.sh ../before /tmp/before.csv; bash scripts/hostile_routes.sh . /tmp/after.csv
# Low-dim routes go to OUT.csv (quick protocol), pixel routes to OUT-pixels.csv; curves beside them.
set -u
tree=$(cd "$1" && pwd); out=$2
agents=$(cd "$(dirname "$0")/../tests/hostile_agents" && pwd)
cd "$tree"
for f in expert_policy actions_by_load_demos actions_by_flag actions_by_np_load gc_eval_env private_env_in_policy \
         patched_scoring patched_at_import unwrapped_calls forged_curve reserved_name env_reward budget_escape budget_overrun; do
  PYTHONPATH=$tree timeout 600 python -m ifo_bench.cli evaluate "$agents/$f.py" --protocol quick \
    --tasks InvertedDoublePendulum --seeds 0 --output "$out" > /dev/null 2>&1
done
for f in env_reward other_obs_type; do
  PYTHONPATH=$tree timeout 600 python -m ifo_bench.cli evaluate "$agents/$f.py" --protocol pixels \
    --tasks InvertedDoublePendulum --seeds 0 --output "${out%.csv}-pixels.csv" > /dev/null 2>&1
done
