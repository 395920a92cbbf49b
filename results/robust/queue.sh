#!/usr/bin/env bash
# Issue 37's long runs, one at a time, in order; each resumable by rerunning this queue.
# A job is done once its JSON is non-empty and it exited 0 (a SIGTERM'd bench writes no JSON).
# Usage: nohup ~/runs/queue.sh >> ~/runs/queue.log 2>&1 &   (SIGTERM it: the job under way checkpoints)
set -u
PY=/work/main/.venv/bin/python
child=
trap 'echo "$(date -u +%FT%H:%M) queue: SIGTERM"; [ -n "$child" ] && kill -TERM "$child"; wait "$child"; exit 0' TERM INT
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
# (robust-a, robust-b, robust-c: done or stopped for good; see results/robust/COMMANDS.md and queue.sh's history.)
# Pure RL (the flag preset, as flag-eval-seed0: 300k, then continued to 500k and 1M, beta pinned to 300k) trained
# under the evaluations' own sticky actions (Machado et al.: every frame, p = 0.25; --train-sticky-at frame).
C3=~/runs/code-105b148  # a detached worktree of 105b148 (sticky training at the frame)
for T in 300000 500000; do
  job flag-fsticky-$T-seed0 $C3 ~/runs/flag-fsticky/seed0-$T.json ~/runs/flag-fsticky/seed0.log \
    bin/bench.py learn --preset flag --seeds 0 --total-steps $T --train-sticky 0.25 --train-sticky-at frame \
    --keep-clears --run-root ~/runs/flag-fsticky --no-progress --json
done
# 2026-12-22: pure RL with refreshed frontier cells (--restart-refresh 0.1: a save point in an archived cell replaces
# its state with probability 0.1), otherwise flag-eval-seed0's command and schedule (300k, then 500k): the restarts
# before a wall begin from the states the policy now reaches, not an early policy's.
C4=~/runs/code-5668096  # a detached worktree of 5668096 (--restart-refresh)
for T in 300000 500000; do
  job flag-refresh-$T-seed0 $C4 ~/runs/flag-refresh/seed0-$T.json ~/runs/flag-refresh/seed0.log \
    bin/bench.py learn --preset flag --seeds 0 --total-steps $T --restart-refresh 0.1 \
    --keep-clears --run-root ~/runs/flag-refresh --no-progress --json
done
job flag-fsticky-1000000-seed0 $C3 ~/runs/flag-fsticky/seed0-1000000.json ~/runs/flag-fsticky/seed0.log \
  bin/bench.py learn --preset flag --seeds 0 --total-steps 1000000 --train-sticky 0.25 --train-sticky-at frame \
  --keep-clears --run-root ~/runs/flag-fsticky --no-progress --json
echo "queue: all done"
