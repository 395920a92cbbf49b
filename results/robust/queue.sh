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
# 2026-12-24: the VM of 2026-12-22 and its ~/runs were lost (flag-refresh-seed0 at 106,120, flag-fsticky-seed0's
# 500k checkpoint and params). flag-refresh-seed0 again from 0 on a new VM, at aae3479 (5668096's code; only a
# config comment and a frontier.py docstring differ): flag-eval-seed0's command plus --restart-refresh 0.1,
# 300k then 500k (beta pinned to 300k, as flag-eval-seed0's continuation).
C5=~/runs/code-aae3479
for T in 300000 500000; do
  job flag-refresh-$T-seed0 $C5 ~/runs/flag-refresh/seed0-$T.json ~/runs/flag-refresh/seed0.log \
    bin/bench.py learn --preset flag --seeds 0 --total-steps $T --restart-refresh 0.1 \
    --keep-clears --run-root ~/runs/flag-refresh --no-progress --json
done
echo "queue: all done"
