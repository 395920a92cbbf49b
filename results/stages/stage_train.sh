#!/usr/bin/env bash
# Issue 39: the demo preset on the stages named, seed 0, 100,000 agent steps each, from the searched paths kept in
# results/stages (no second search), from a detached worktree of CODE. One run at a time; SIGTERM checkpoints, and
# rerunning the script resumes. Usage: nohup stage_train.sh CODE W-S [W-S ...] >> ~/runs/stages/train.log 2>&1 &
set -u
code=$1; shift
dir=~/runs/code-$code; PY=/work/main/.venv/bin/python
[ -d "$dir" ] || git -C /work/main worktree add --detach "$dir" "$code" >/dev/null 2>&1 || { echo "no worktree for $code"; exit 1; }
child=
trap 'echo "$(date -u +%FT%H:%M) stages: SIGTERM"; [ -n "$child" ] && kill -TERM "$child"; wait "$child"; exit 0' TERM INT
for S in "$@"; do
  R=~/runs/stages/$S; mkdir -p "$R/.demo-cache"
  cp -n "$dir/results/stages/demo-$S-paper-skip4-paper.json" "$R/.demo-cache/" || { echo "$S: no cached path"; exit 1; }
  [ -s "$R/seed0-100000.json" ] && { echo "$S: done"; continue; }
  echo "$(date -u +%FT%H:%M) $S: start/resume"
  (cd "$dir" && PYTHONPATH=$dir exec "$PY" bin/bench.py learn --preset demo --world "${S%-*}" --stage "${S#*-}" --seeds 0 \
    --total-steps 100000 --keep-clears --run-root "$R" --no-progress --json > "$R/seed0-100000.json.part" 2>> "$R/bench.log") &
  child=$!; wait "$child"; rc=$?; child=
  [ $rc -eq 0 ] && [ -s "$R/seed0-100000.json.part" ] || { echo "$(date -u +%FT%H:%M) $S: stopped rc=$rc"; exit 1; }
  mv "$R/seed0-100000.json.part" "$R/seed0-100000.json"; echo "$(date -u +%FT%H:%M) $S: done"
done
echo "stages: all done"
