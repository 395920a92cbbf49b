#!/usr/bin/env bash
# Session 10: after ft-plain reaches 600k, screen 400k and 600k on the same draws (seed 124), the higher rate at
# epsilon 0.02 gets the finals (a tie: 600k, the later), then 1,000 episodes each way (3003, 3004) and the probe.
set -u
PY=/work/main/.venv/bin/python; C=/root/runs/code-6653ba4; R=/root/runs; S=$R/ft-plain/screens; F=$R/final
while [ ! -s $R/ft-plain/ft-plain-600000.json ]; do sleep 30; done
cp $R/ft-plain/flag-seed0/config.json $R/ship/ft600/ && cp $R/ft-plain/flag-seed0/params.msgpack $R/ship/ft600/params.msgpack
cp $R/ship/ft600/params.msgpack $R/ship/ft600/clear.msgpack
ev() { echo "$(date -u +%FT%H:%M) $*"; (cd $C && PYTHONPATH=$C $PY bin/evaluate.py "$@"); }
ev $R/ship/ft600 --episodes 100 --epsilon 0.02 --seed 124 --envs 2 --json > $S/ft-plain-seed0-last-600k-eps002-seed124.json
ev $R/ship/ft400 --episodes 100 --epsilon 0.02 --seed 124 --envs 2 --json > $S/ft-plain-seed0-last-400k-eps002-seed124.json
ev $R/ship/ft600 --episodes 100 --epsilon 0.02 --sticky 0.25 --seed 125 --envs 2 --json > $S/ft-plain-seed0-last-600k-sticky025-eps002-seed125.json
W=$($PY - <<'PY'
import json
a = json.load(open("/root/runs/ft-plain/screens/ft-plain-seed0-last-600k-eps002-seed124.json"))["win_rate"]
b = json.load(open("/root/runs/ft-plain/screens/ft-plain-seed0-last-400k-eps002-seed124.json"))["win_rate"]
print("ft600" if a >= b else "ft400")
PY
)
echo "$(date -u +%FT%H:%M) finals: $W"
ev $R/ship/$W --episodes 1000 --epsilon 0.02 --seed 3003 --envs 2 --json > $F/$W-eps002-seed3003.json
ev $R/ship/$W --episodes 1000 --epsilon 0.02 --sticky 0.25 --seed 3004 --envs 2 --json > $F/$W-sticky025-eps002-seed3004.json
echo "$(date -u +%FT%H:%M) probe"
(cd $C && PYTHONPATH=$C $PY bin/perturb.py $R/ship/$W/params.msgpack --every 4 --csv $F/$W-every4.csv --json > $F/$W-every4.json)
echo "$(date -u +%FT%H:%M) finals done"
