#!/usr/bin/env bash
# Works through a queue of commands (one `python scripts/tune.py ...` or `ifo-bench evaluate ...` per line, '#' for
# comments), re-reading the file after each run so that lines appended later are picked up.
# Start one worker per core:  for w in 1 2; do nohup bash scripts/tuning_worker.sh QUEUE > LOG.$w 2>&1 & done
# Each line is claimed before it runs: a folder per line holding the claiming worker's pid, made under a lock.
# A claim whose worker is gone (killed, or the machine restarted with /tmp kept) is taken over, so a restarted
# worker resumes the runs that were killed; tune.py and ifo-bench evaluate skip the runs that finished.
set -u
queue=$1
claims=${CLAIMS:-/tmp/ifo-tuning-claims}
mkdir -p "$claims"

claim() {  # claim ID: succeeds if the line is free or its worker is gone
  local dir=$claims/$1 owner
  (
    flock 9
    if [[ -d "$dir" ]]; then
      owner=$(cat "$dir/pid" 2>/dev/null || echo "")
      # a live worker of this queue still owns it (a pid reused by another program does not count)
      if [[ -n "$owner" ]] && tr '\0' ' ' 2>/dev/null < "/proc/$owner/cmdline" | grep -q "tuning_worker.sh"; then
        exit 1
      fi
    fi
    mkdir -p "$dir" && echo $$ > "$dir/pid"
  ) 9> "$claims/.lock"
}

while true; do
  ran=0
  while IFS= read -r line; do
    [[ -z "$line" || "$line" == \#* ]] && continue
    id=$(printf '%s' "$line" | sha1sum | cut -c1-16)
    claim "$id" || continue
    echo "== $(date -u +%H:%M:%S) $line"
    bash -c "$line" 2>&1 | grep -v " iteration " || true
    ran=1
    break
  done < "$queue"
  [[ $ran == 0 ]] && break
done
echo "== $(date -u +%H:%M:%S) queue done"
