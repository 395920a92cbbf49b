#!/usr/bin/env bash
# Session 10: once fork-sticky's train.py exits, screen its last params (100 each way, seeds 126, 127), then the
# fresh-clone suite, alone.
set -u
while pgrep -f "bin/train.py --fork" >/dev/null; do sleep 15; done
PY=/work/main/.venv/bin/python; C=/root/runs/code-6f2a356; D=/root/runs/fork-sticky/flag-seed0; S=/root/runs/fork-sticky/screens
mkdir -p $S; cd $C
echo "$(date -u +%FT%H:%M) screens" >&2
PYTHONPATH=$C $PY bin/evaluate.py $D --params last --episodes 100 --epsilon 0.02 --seed 126 --envs 2 --json > $S/fork-sticky-last-eps002-seed126.json
PYTHONPATH=$C $PY bin/evaluate.py $D --params last --episodes 100 --epsilon 0.02 --sticky 0.25 --seed 127 --envs 2 --json > $S/fork-sticky-last-sticky025-eps002-seed127.json
echo "$(date -u +%FT%H:%M) suite" >&2
d=$(mktemp -d); git clone -q /work/main $d; cd $d; git log --oneline -1 >&2
( time make test ) > /root/runs/suite-session10.log 2>&1; echo "rc $?" >> /root/runs/suite-session10.log
echo "$(date -u +%FT%H:%M) done" >&2
