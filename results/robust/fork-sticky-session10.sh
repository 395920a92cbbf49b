#!/usr/bin/env bash
# Session 10: after the finals, fork ft-plain's 600k checkpoint under the evaluations' per-frame sticky actions
# (in-run evaluations under them too), everything else as ft-plain, to 800k; resumable with --resume.
set -u
while ! grep -q "finals done" <(grep -A1000 "seed 3004" ~/runs/finals.log); do sleep 20; done
C=~/runs/code-6f2a356; D=~/runs/fork-sticky/flag-seed0; mkdir -p ~/runs/fork-sticky
cd $C
if [ -d $D ]; then ARGS=(--resume $D --total-steps 800000); else
  ARGS=(--fork ~/runs/ft-plain/flag-seed0 --run-dir $D --train-sticky 0.25 --train-sticky-at frame --eval-sticky 0.25 --total-steps 800000); fi
echo "$(date -u +%FT%H:%M) fork-sticky: ${ARGS[*]}"
PYTHONPATH=$C exec /work/main/.venv/bin/python bin/train.py "${ARGS[@]}" --no-progress
