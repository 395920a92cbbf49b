#!/usr/bin/env bash
# Session 11: ft-plain's 600k checkpoint forked with a quarter of the learning rate (--lr 6.25e-5, the paper's 2.5e-4 / 4),
# nothing else changed, to 800k: does a smaller step settle the policy that churns on ft-plain's plateau? Then its
# last params on the draws both other arms were screened on (seeds 126, 127), then the queue again (issue 38's DQN).
# Resumable: rerun it (a run dir that exists is resumed).
set -u
PY=/work/main/.venv/bin/python; C=/root/runs/code-e8e779b; D=/root/runs/fork-lr/flag-seed0; S=/root/runs/fork-lr/screens
mkdir -p /root/runs/fork-lr $S; cd $C
if [ -d $D ]; then ARGS=(--resume $D --total-steps 800000); else
  ARGS=(--fork /root/runs/ft-plain-600k-linked --run-dir $D --lr 0.0000625 --total-steps 800000); fi
echo "$(date -u +%FT%H:%M) fork-lr: ${ARGS[*]}" >&2
PYTHONPATH=$C $PY bin/train.py "${ARGS[@]}" --no-progress || { echo "$(date -u +%FT%H:%M) fork-lr: stopped rc=$?" >&2; exit 1; }
echo "$(date -u +%FT%H:%M) screens" >&2
PYTHONPATH=$C $PY bin/evaluate.py $D --params last --episodes 100 --epsilon 0.02 --seed 126 --envs 2 --json > $S/fork-lr-last-800k-eps002-seed126.json
PYTHONPATH=$C $PY bin/evaluate.py $D --params last --episodes 100 --epsilon 0.02 --sticky 0.25 --seed 127 --envs 2 --json > $S/fork-lr-last-800k-sticky025-eps002-seed127.json
echo "$(date -u +%FT%H:%M) screens done; the queue again" >&2
cd /root/runs && exec /root/runs/queue.sh 6653ba4 >> /root/runs/queue.log 2>&1
