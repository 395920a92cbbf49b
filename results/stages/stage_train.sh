#!/usr/bin/env bash
# Issue 39: the demo preset on world 1's other stages, seed 0, 100,000 agent steps each, from the searched paths
# kept in results/stages (no second search). One run at a time; SIGTERM checkpoints.
set -u
cd /work/main
for S in 1-2 1-4 1-3; do
  R=~/runs/stages/$S; mkdir -p $R/.demo-cache
  cp -n results/stages/demo-$S-paper-skip4-paper.json $R/.demo-cache/
  [ -s $R/seed0-100000.json ] && continue
  echo "$(date -u +%FT%H:%M) $S: start/resume"
  .venv/bin/python bin/bench.py learn --preset demo --world ${S%-*} --stage ${S#*-} --seeds 0 --total-steps 100000 \
    --keep-clears --run-root $R --no-progress --json > $R/seed0-100000.json.part 2>> $R/bench.log \
    && mv $R/seed0-100000.json.part $R/seed0-100000.json || { echo "$(date -u +%FT%H:%M) $S: stopped"; exit 1; }
  echo "$(date -u +%FT%H:%M) $S: done"
done
