#!/usr/bin/env bash
# Issue 37's long runs, one at a time, in order; each resumable by rerunning this queue.
# A job is done once its JSON is non-empty and it exited 0 (a SIGTERM'd bench writes no JSON).
# Usage: nohup ~/runs/queue.sh >> ~/runs/queue.log 2>&1 &   (SIGTERM it: the job under way checkpoints)
set -u
PY=/work/main/.venv/bin/python
child=
trap 'echo "$(date -u +%FT%H:%M) queue: SIGTERM"; [ -n "$child" ] && kill -TERM "$child"; wait "$child"; exit 0' TERM INT
tree() {  # tree COMMIT: the path of a detached worktree of COMMIT, made if a new VM has none
  local dir=~/runs/code-$1
  [ -d "$dir" ] || git -C /work/main worktree add --detach "$dir" "$1" >/dev/null 2>&1 || { echo "no worktree for $1"; exit 1; }
  echo "$dir"
}
job() {  # job NAME CODE_DIR JSON LOG COMMAND...
  local name=$1 code=$2 json=$3 log=$4; shift 4
  mkdir -p "$(dirname "$json")"
  if [ -s "$json" ]; then echo "$name: done ($json)"; return 0; fi
  echo "$(date -u +%FT%H:%M) $name: start/resume"
  (cd "$code" && PYTHONPATH=$code exec "$PY" "$@" > "$json.part" 2>> "$log") & child=$!
  wait "$child"; local rc=$?; child=
  if [ $rc -eq 0 ] && [ -s "$json.part" ]; then mv "$json.part" "$json"; echo "$(date -u +%FT%H:%M) $name: done"; return 0; fi
  echo "$(date -u +%FT%H:%M) $name: stopped rc=$rc"; exit 1
}
# The rule written before a run's 300k figures (results/robust/COMMANDS.md, 2026-12-24T11:25): on to 500k with a
# greedy clear by 300k, or a mean of `mean_max_x` over the 250k-300k evaluations of at least flag-eval-seed0's 1,738.
goes_on() {  # goes_on EVALUATIONS_CSV
  "$PY" - "$1" <<'PY'
import csv, sys
rows = [r for r in csv.DictReader(open(sys.argv[1])) if int(r["agent_steps"]) <= 300_000]
late = [float(r["mean_max_x"]) for r in rows if int(r["agent_steps"]) >= 250_000]
clear = any(r["greedy_flag"] == "1" for r in rows)
mean = sum(late) / len(late)
print(f"rule at 300k: greedy clear {clear}, mean max x_pos 250k-300k {mean:.0f} over {len(late)} (bar: flag-eval-seed0's 1,737.7)")
sys.exit(0 if clear or mean >= 1737.68 else 1)
PY
}
# Earlier jobs (flag-refresh-seed0, flag-tepsilon-seed0 to 500k) are in git history and results/robust/COMMANDS.md.
# 2026-12-24, session 2: a new VM again (~/runs gone, flag-tepsilon-seed0's 500k checkpoint with it), so every job
# must end within one session (~100 agent steps/s here: 1M takes ~3 h, more than a session holds).
# (A 1M job after it, to be SIGTERM'd at the session's end, was dropped: its checkpoint would most likely be lost
# with the VM, and the CPU went to this session's evaluations; results/robust/COMMANDS.md 15:10.)
# The recipe on a second seed (issue 37 asks for 2 of seeds 0-2), with the online params' moving average kept
# (--average-updates 1000, ~4,000 agent steps: it changes neither training nor evaluations, tested), and the
# evaluations' epsilon episodes under sticky actions so that the best snapshot is chosen for play off the path.
TE=~/runs/flag-tepsilon
C7=$(tree 37e8949)
for T in 300000 500000; do
  job flag-tepsilon-$T-seed1 $C7 $TE/seed1-$T.json $TE/seed1.log \
    bin/bench.py learn --preset flag --seeds 1 --total-steps $T --target-epsilon 0.05 --average-updates 1000 \
    --eval-sticky 0.25 --keep-clears --run-root $TE --no-progress --json
done
echo "queue: all done"
