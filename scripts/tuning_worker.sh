#!/usr/bin/env bash
# Works through a queue of commands (one `python scripts/tune.py ...` or `ifo-bench evaluate ...` per line, '#' for
# comments), re-reading the file after each run so that lines appended later are picked up.
# Start one worker per core:  for w in 1 2; do nohup bash scripts/tuning_worker.sh QUEUE > LOG.$w 2>&1 & done
# Each line is claimed (mkdir is atomic) before it runs; after a kill, remove the claims folder
# and start again: tune.py and ifo-bench evaluate skip the runs that finished.
set -u
queue=$1
claims=${CLAIMS:-/tmp/ifo-tuning-claims}
mkdir -p "$claims"
while true; do
  ran=0
  while IFS= read -r line; do
    [[ -z "$line" || "$line" == \#* ]] && continue
    id=$(printf '%s' "$line" | sha1sum | cut -c1-16)
    mkdir "$claims/$id" 2>/dev/null || continue
    echo "== $(date -u +%H:%M:%S) $line"
    bash -c "$line" 2>&1 | grep -v " iteration " || true
    ran=1
    break
  done < "$queue"
  [[ $ran == 0 ]] && break
done
echo "== $(date -u +%H:%M:%S) queue done"
