#!/usr/bin/env bash
# The long runs of issues 22 and 23, one at a time, in order; each resumable by its own command.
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
C=~/runs/code-42018ce  # machine lost again 2026-12-18 (~/runs gone): demo seed 2 anew, then the ablations
F=~/runs/flag-eval
job demo-seed2 $C ~/runs/demo/seed2.json ~/runs/demo/seed2.log \
  bin/bench.py learn --preset demo --seeds 2 --total-steps 100000 --keep-clears --run-root ~/runs/demo --no-progress --json
job demo-nobackward $C ~/runs/demo-nobackward/seed0.json ~/runs/demo-nobackward/seed0.log \
  bin/bench.py learn --preset demo --restarts none --seeds 0 --total-steps 100000 --run-root ~/runs/demo-nobackward --no-progress --json
job demo-spread $C ~/runs/demo-spread/seed0.json ~/runs/demo-spread/seed0.log \
  bin/bench.py learn --preset demo --backward-spread 0.2 --seeds 0 --total-steps 100000 --run-root ~/runs/demo-spread --no-progress --json
job demo-frontier $C ~/runs/demo-frontier/seed0.json ~/runs/demo-frontier/seed0.log \
  bin/bench.py learn --preset demo --restarts frontier --restart-weights failures --seeds 0 --total-steps 100000 --run-root ~/runs/demo-frontier --no-progress --json
echo "queue: all done"
