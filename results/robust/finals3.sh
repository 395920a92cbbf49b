#!/usr/bin/env bash
# Session 11: fork-lr's 800k last params won 61 of 100 at epsilon 0.02 (seed 126; the plain arm 46, the rule: more than
# 46 and at least 60) and 39 under sticky actions (seed 127): the finals, 1,000 each way on seeds 3005 and 3006, the
# probe, then the queue again (issue 38's DQN).
set -u
PY=/work/main/.venv/bin/python; C=/root/runs/code-e8e779b; D=/root/runs/fork-lr/flag-seed0; F=/root/runs/final; W=fork-lr-800k
mkdir -p $F
ev() { echo "$(date -u +%FT%H:%M) $*" >&2; (cd $C && PYTHONPATH=$C $PY bin/evaluate.py "$@"); }
ev $D --params last --episodes 1000 --epsilon 0.02 --seed 3005 --envs 2 --json > $F/$W-eps002-seed3005.json
ev $D --params last --episodes 1000 --epsilon 0.02 --sticky 0.25 --seed 3006 --envs 2 --json > $F/$W-sticky025-eps002-seed3006.json
echo "$(date -u +%FT%H:%M) probe" >&2
(cd $C && PYTHONPATH=$C $PY bin/perturb.py $D/params.msgpack --every 4 --csv $F/$W-every4.csv --json > $F/$W-every4.json)
echo "$(date -u +%FT%H:%M) finals done; the queue again" >&2
cd /root/runs && exec /root/runs/queue.sh 6653ba4 >> /root/runs/queue.log 2>&1
