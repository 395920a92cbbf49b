#!/usr/bin/env bash
# Session 10, the finals of finals.sh (whose choice step failed: its log lines went into the screens' JSON, fixed by hand):
# 600k won the screen (67 % against 51 % on seed 124), so ft600 gets the finals.
set -u
PY=/work/main/.venv/bin/python; C=/root/runs/code-6653ba4; R=/root/runs; F=$R/final; W=ft600
ev() { echo "$(date -u +%FT%H:%M) $*" >&2; (cd $C && PYTHONPATH=$C $PY bin/evaluate.py "$@"); }
ev $R/ship/$W --episodes 1000 --epsilon 0.02 --seed 3003 --envs 2 --json > $F/$W-eps002-seed3003.json
ev $R/ship/$W --episodes 1000 --epsilon 0.02 --sticky 0.25 --seed 3004 --envs 2 --json > $F/$W-sticky025-eps002-seed3004.json
echo "$(date -u +%FT%H:%M) probe" >&2
(cd $C && PYTHONPATH=$C $PY bin/perturb.py $R/ship/$W/params.msgpack --every 4 --csv $F/$W-every4.csv --json > $F/$W-every4.json)
echo "$(date -u +%FT%H:%M) finals done" >&2
