#!/usr/bin/env bash
# The Figure 4 campaign across sessions. A session's results/ does not survive it, so the campaign's state
# (rows, curves, snapshots of the runs in progress, the workers' logs: results/pixels-* and the re-runs'
# results/rerun-*, the low-dim rows the queue re-runs for a settings change; and the snapshots of tuning runs in
# progress, scripts/tuning_runs/*.snapshots, whose rows and curves are committed on main anyway) is saved into
# scripts/campaign_runs/ and committed on main, in a commit of that folder alone. main is the only thing that
# reaches the next session for sure: a new machine gets a fresh clone of main, without other branches or worktrees
# (the branch campaign-state that held this state until 17 Dec 2026 was lost that way, with two runs' snapshots).
# Only the newest snapshot of each run in progress is saved (a few MB a save); the finished rows reach the record by
# ifo-bench submit, as any agent's do.
#
#   . .venv/bin/activate && bash scripts/figure4_campaign.sh start COMMIT   # at a session's start
#   bash scripts/figure4_campaign.sh save                                   # before it ends (and now and then)
#   bash scripts/figure4_campaign.sh status                                 # runs done, running, left; hours to go
#   git log -1 --stat -- scripts/campaign_runs                              # what the last save holds
#
# start: (WORKERS=1 for one worker) puts the saved state back into results/ (never over newer files there), refuses
#        (FORCE=1 overrides) where a run's snapshot is of a commit that neither COMMIT nor a side queue runs, marks
#        each queue line whose runs have all finished `# done:` (scripts/queue_status.py --mark-done), makes a
#        worktree of COMMIT beside the checkout (its results/ and scripts/tuning_runs are the checkout's), and starts
#        two workers on scripts/figure4_queue.txt in it: finished runs are skipped, and runs killed at the last
#        session's end resume from their snapshots (they must run at the commit that wrote them: a snapshot of
#        other code is refused and the run starts again). Then one worker for each line of scripts/side_queues.txt
#        (QUEUE COMMIT: another issue's tuning queue, in a worktree of its own commit; `QUEUE COMMIT then QUEUE2
#        COMMIT2`: the second queue once the first is done, in the same worker; SIDE_QUEUES=0 starts none). A start
#        while workers run tops up: a worker already running with the same queues, commits and claims is counted,
#        not started again.
# save:  copies results/{pixels,rerun}-*.csv (less the claims of runs in progress), their curves, the newest snapshot
#        of each run in progress and the workers' logs into scripts/campaign_runs/, and commits that folder alone
#        on the checkout's branch (main): other staged changes stay staged and uncommitted.
# status: scripts/queue_status.py on the campaign's queue and the side queues: each run done, failed, running (how
#        far), interrupted, waiting or held, and the hours of one worker left at the rates measured so far.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
saved=scripts/campaign_runs
side=scripts/side_queues.txt  # QUEUE COMMIT per line: other issues' tuning queues that start alongside
prune_finished() {  # remove the snapshots and the partial curve of runs whose row is in (as ifo-bench evaluate does
  # when it writes the row and the curve): a run that ended after a session's last save, on a machine whose results/
  # outlived the session, would otherwise get the saved ones back at the next start and keep them in every save
  python - <<'EOF'
import glob

from ifo_bench.curves import curve_name, curves_dir, partial_curve_path
from ifo_bench.results import read_results
from ifo_bench.snapshot import remove_snapshots, snapshot_path

for csv in glob.glob("results/pixels-*.csv") + glob.glob("results/rerun-*.csv") + glob.glob("scripts/tuning_runs/*.csv"):
    for row in read_results(csv).query("status == 'ok'").to_dict("records"):
        remove_snapshots(snapshot_path(csv, curve_name(row).removesuffix(".csv")))
        if (curves_dir(csv) / curve_name(row)).exists():  # the run's own curve is in: the partial is a killed attempt's
            partial_curve_path(csv, row).unlink(missing_ok=True)
EOF
}

stranded_snapshots() {  # stranded_snapshots COMMIT...: refuse (exit 2) if a run in progress has its newest
  # snapshot from a commit none of these runs: a worker at another commit would start that run again from step 0
  python - "$@" <<'EOF'
import glob
import sys
from pathlib import Path

from ifo_bench.snapshot import snapshot_header

commits = set(sys.argv[1:])
stranded = []
for path in sorted(glob.glob("results/*-*.snapshots/*.snapshot") + glob.glob("scripts/tuning_runs/*.snapshots/*.snapshot")):
    try:
        header = snapshot_header(Path(path))
    except Exception:  # a damaged snapshot resumes nothing wherever it is run
        continue
    commit = str(header["identity"].get("git_commit", "")).removesuffix("-dirty")
    if commit not in commits:
        stranded.append(f"  {path}: {header['counters'].get('steps_used', 0):,} steps, written at {commit[:7]}")
if stranded:
    print("these runs resume only at the commit that wrote their snapshot, which no worker of this start runs:",
          *stranded, "start at that commit (the last closing note names it), or, if those runs are abandoned,",
          "remove their snapshots, or FORCE=1 to start them again from step 0", sep="\n", file=sys.stderr)
    sys.exit(2)
EOF
}

side_chains() {  # each well-formed line of scripts/side_queues.txt as QUEUE COMMIT [QUEUE COMMIT ...] (the
  # `then`s dropped), one line each; a malformed line is named on stderr and left out
  local words i pairs
  [ -f "$side" ] || return 0
  while read -r -a words; do
    case "${words[0]:-#}" in \#*) continue ;; esac
    pairs=()
    for ((i = 0; i < ${#words[@]}; i += 3)); do  # QUEUE COMMIT [then QUEUE COMMIT ...]
      if [ -z "${words[i + 1]:-}" ] || { [ -n "${words[i + 2]:-}" ] && [ "${words[i + 2]}" != then ]; }; then
        echo "$side: '${words[*]}' is not QUEUE COMMIT [then QUEUE COMMIT ...]; that line is left out" >&2
        continue 2
      fi
      pairs+=("${words[i]}" "${words[i + 1]}")
    done
    echo "${pairs[*]}"
  done < "$side"
}

copy_snapshots() {  # copy_snapshots DEST FILE...: each snapshot into DEST/<the name of its folder>/
  local dest=$1 path folder
  shift
  for path in "$@"; do
    folder=$dest/$(basename "$(dirname "$path")")
    mkdir -p "$folder" && cp "$path" "$folder"/
  done
}

tree_of() {  # tree_of COMMIT: the worktree of COMMIT beside the checkout (made once), its results/ and
  # scripts/tuning_runs the checkout's
  local tree
  tree=$(dirname "$root")/campaign-$1
  if [ ! -d "$tree" ]; then
    git worktree add --detach "$tree" "$1" >&2
    (cd "$tree" && rm -rf results scripts/tuning_runs && ln -s "$root/results" results \
      && ln -s "$root/scripts/tuning_runs" scripts/tuning_runs && ln -s agents ifo_bench_agents)
  fi
  echo "$tree"
}

start_worker() {  # start_worker LOG TREE QUEUE CLAIMS [TREE QUEUE CLAIMS ...]: one worker through the checkout's
  # QUEUEs in turn (the next once the one before is done), each running its TREE's code
  local log=$1
  shift
  # the checkout's worker script (the queue machinery is no part of a run's computation), the tree's code
  # fds beyond 2 closed: a worker must not hold the pipe of whatever started it (a caller waiting on it hangs)
  # exec: no shell stays behind holding the caller's stdout (a caller reading it until EOF would wait for the worker)
  (for fd in $(ls /proc/$BASHPID/fd); do [ "$fd" -gt 2 ] && eval "exec $fd>&-"; done
   exec setsid nohup bash -c '
     worker=$1 root=$2
     shift 2
     while [ $# -ge 3 ]; do
       mkdir -p "$3"
       (cd "$1" && CLAIMS=$3 PYTHONPATH=$1 bash "$worker" "$root/$2") || true
       shift 3
     done' chain "$root/scripts/tuning_worker.sh" "$root" "$@" < /dev/null >> "$log" 2>&1) &
}

campaign_queues() {  # the campaign's queue and each side queue, a line each
  local pairs i
  echo scripts/figure4_queue.txt
  while read -r -a pairs; do
    for ((i = 0; i < ${#pairs[@]}; i += 2)); do echo "${pairs[i]}"; done
  done < <(side_chains 2>/dev/null)
}

live_workers() {  # live_workers TREE QUEUE CLAIMS [...]: how many workers start_worker started with exactly these
  # arguments are alive (a second start tops up what is missing instead of doubling the workers)
  local want n=0 f args
  want=$(printf '%s\n' chain "$root/scripts/tuning_worker.sh" "$root" "$@")
  for f in /proc/[0-9]*/cmdline; do
    args=$(tr '\0' '\n' 2>/dev/null < "$f" | sed -n '/^chain$/,$p') || continue
    [ "$args" = "$want" ] && n=$((n + 1))
  done
  echo "$n"
}

case "${1:-}" in
  start)
    commit=$(git rev-parse --short "${2:?give the commit the campaign runs at}")
    mkdir -p results
    if [ -d "$saved" ]; then
      for item in "$saved"/*; do
        case "$(basename "$item")" in
          logs) ;;
          tuning) mkdir -p scripts/tuning_runs && cp -rn "$item"/. scripts/tuning_runs/ ;;
          *) cp -rn "$item" results/ ;;
        esac
      done
    fi
    prune_finished  # a saved snapshot of a run that has finished since must not come back
    if [ "${FORCE:-0}" != 1 ]; then
      side_commits=()
      if [ "${SIDE_QUEUES:-1}" != 0 ]; then
        while read -r -a pairs; do
          for ((i = 1; i < ${#pairs[@]}; i += 2)); do side_commits+=("$(git rev-parse "${pairs[i]}")"); done
        done < <(side_chains 2>/dev/null)  # a malformed line is named below, where its worker is not started
      fi
      stranded_snapshots "$(git rev-parse "$commit")" "${side_commits[@]}"
    fi
    # lines whose runs have all finished become `# done:` lines, which the workers pass over (each would cost a
    # worker a command's start, ~7 s; the queue's ~200 took both workers ~12 minutes at every start)
    mapfile -t queues < <(campaign_queues)
    python scripts/queue_status.py --mark-done "${queues[@]}" \
      || echo "the finished lines could not be marked: the workers pass over each by running it" >&2
    tree=$(tree_of "$commit")
    claims=${CLAIMS:-/tmp/figure4-claims-$commit}  # workers started later share the claims
    live=$(live_workers "$tree" scripts/figure4_queue.txt "$claims")
    for w in $(seq $((live + 1)) "${WORKERS:-2}"); do
      start_worker "/tmp/figure4-worker-$commit-$w.log" "$tree" scripts/figure4_queue.txt "$claims"
    done
    started=$(( ${WORKERS:-2} > live ? ${WORKERS:-2} - live : 0 ))
    echo "$started worker(s) started on scripts/figure4_queue.txt in $tree, $live already running" \
      "(logs: /tmp/figure4-worker-$commit-*.log)"
    # the side queues (other issues' tuning runs), one worker each at its own commit, unless SIDE_QUEUES=0
    if [ "${SIDE_QUEUES:-1}" != 0 ]; then
      while read -r -a pairs; do
        chain=() names=()
        for ((i = 0; i < ${#pairs[@]}; i += 2)); do
          queue=${pairs[i]} side_commit=$(git rev-parse --short "${pairs[i + 1]}")
          name=$(basename "$queue" .txt)-$side_commit
          chain+=("$(tree_of "$side_commit")" "$queue" "/tmp/side-claims-$name")
          names+=("$queue at $side_commit")
        done
        log=/tmp/side-worker-$(basename "${pairs[0]}" .txt)-$(git rev-parse --short "${pairs[1]}").log
        then_part=""
        for n in "${names[@]:1}"; do then_part+=", then $n"; done
        if [ "$(live_workers "${chain[@]}")" -gt 0 ]; then
          echo "a worker on ${names[0]}$then_part is already running (log: $log)"
          continue
        fi
        start_worker "$log" "${chain[@]}"
        echo "1 worker on ${names[0]}$then_part (log: $log)"
      done < <(side_chains)
    fi
    ;;
  save)
    prune_finished
    rm -rf "$saved"
    mkdir -p "$saved"
    shopt -s nullglob
    # Snapshots, then rows, then curves, while the workers go on: a run writes its curve before its row and
    # removes its snapshots after it, so every saved row has its saved curve (curves copied first lost the curve of
    # a run that ended in between, 18 Dec 2026), and a run that ends in between leaves its row and a snapshot that
    # the next start prunes. The newest snapshot of each run (the one before it stays here), in a folder of its name:
    copy_snapshots "$saved" results/{pixels,rerun}-*.snapshots/*.snapshot
    copy_snapshots "$saved/tuning" scripts/tuning_runs/*.snapshots/*.snapshot  # tuning runs in progress (tune.py)
    for csv in results/{pixels,rerun}-*.csv; do
      python - "$csv" "$saved/$(basename "$csv")" <<'EOF'
import sys

from ifo_bench.results import read_results, write_results

frame = read_results(sys.argv[1])
write_results(sys.argv[2], frame[frame["status"] != "running"])  # a claim's pid means nothing in another session
EOF
    done
    for path in results/{pixels,rerun}-*.curves; do cp -r "$path" "$saved"/; done
    mkdir -p "$saved/logs"
    for log in /tmp/figure4-worker-*.log /tmp/side-worker-*.log; do cp "$log" "$saved/logs/"; done
    # a commit of the folder alone (a pathspec commit: whatever else is staged stays staged)
    git add -A "$saved"
    if git diff --cached --quiet -- "$saved"; then
      echo "nothing new to save in $saved"
    else
      git commit -q -m "Figure 4 campaign state, $(date -u +%Y-%m-%dT%H:%MZ) (bash scripts/figure4_campaign.sh save): $(ls "$saved" | grep -v logs | tr '\n' ' ')" -- "$saved"
      echo "saved into $saved and committed ($(git rev-parse --short HEAD)): $(ls "$saved" | tr '\n' ' ')"
    fi
    ;;
  status)
    mapfile -t queues < <(campaign_queues)
    python scripts/queue_status.py "${queues[@]}"
    ;;
  *)
    echo "usage: bash scripts/figure4_campaign.sh start COMMIT | save | status" >&2
    exit 2
    ;;
esac
