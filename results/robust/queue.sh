#!/usr/bin/env bash
# Issue 37's long runs, one at a time, in order; each resumable by rerunning this queue.
# A job is done once its JSON is non-empty and it exited 0 (a SIGTERM'd bench writes no JSON).
# Usage: nohup ~/runs/queue.sh >> ~/runs/queue.log 2>&1 &   (SIGTERM it: the job under way checkpoints)
set -u
PY=/work/main/.venv/bin/python
child=
trap 'echo "$(date -u +%FT%H:%M) queue: SIGTERM"; [ -n "$child" ] && kill -TERM "$child"; wait "$child"; exit 0' TERM INT
tree() {  # tree COMMIT: the path of a detached worktree of COMMIT, made if a new VM has none
  local dir=~/runs/code-$1
  [ -d "$dir" ] || git -C /work/main worktree add --detach "$dir" "$1" >/dev/null 2>&1 || { echo "no worktree for $1"; exit 1; }
  echo "$dir"
}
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
# The rule written before a run's 300k figures (results/robust/COMMANDS.md, 2026-12-24T11:25): on to 500k with a
# greedy clear by 300k, or a mean of `mean_max_x` over the 250k-300k evaluations of at least flag-eval-seed0's 1,738.
goes_on() {  # goes_on EVALUATIONS_CSV
  "$PY" - "$1" <<'PY'
import csv, sys
rows = [r for r in csv.DictReader(open(sys.argv[1])) if int(r["agent_steps"]) <= 300_000]
late = [float(r["mean_max_x"]) for r in rows if int(r["agent_steps"]) >= 250_000]
clear = any(r["greedy_flag"] == "1" for r in rows)
mean = sum(late) / len(late)
print(f"rule at 300k: greedy clear {clear}, mean max x_pos 250k-300k {mean:.0f} over {len(late)} (bar: flag-eval-seed0's 1,737.7)")
sys.exit(0 if clear or mean >= 1737.68 else 1)
PY
}
# Earlier jobs (flag-refresh-seed0, flag-tepsilon-seed0 to 500k) are in git history and results/robust/COMMANDS.md.
# 2026-12-24, session 2: a new VM again (~/runs gone, flag-tepsilon-seed0's 500k checkpoint with it), so every job
# must end within one session (~100 agent steps/s here: 1M takes ~3 h, more than a session holds).
# (A 1M job after it, to be SIGTERM'd at the session's end, was dropped: its checkpoint would most likely be lost
# with the VM, and the CPU went to this session's evaluations; results/robust/COMMANDS.md 15:10.)
# Earlier: flag-tepsilon-seed1 to 300k and 500k (37e8949), done 2026-12-24 session 2; see git history.
# 2026-12-24, session 5: the VM outlived a session for the first time, so the 1M re-make goes on across sessions
# (SIGTERM'd at each session's end, resumed by rerunning this queue; a lost VM costs the run, never the record).
# The flag preset, seed 0, as flag-eval-seed0 (the 66 % run whose params were lost), with every greedy clear kept
# (--keep-clears) for the snapshot ensemble and for shipping; 500k first so that its fresh figures exist on the way.
# 2026-12-25, session 8: first a fine-tune of the shipped agent (flag-tepsilon-seed0's 420k clear) under the evaluations'
# per-frame sticky actions at epsilon 0.05 (--init-params, bcb0fcc): does robustness come from training on top of a
# policy that already clears, where flag-fsticky from scratch learned the level too slowly? The re-make waits.
F2=~/runs/finetune
C9=$(tree bcb0fcc)
job ft-sticky-100000 $C9 $F2/ft-sticky-100000.json $F2/ft-sticky.log \
  bin/bench.py learn --preset flag --seeds 0 --target-epsilon 0.05 --init-params $C9/models/ddqn-1-1.msgpack \
  --epsilon-start 0.05 --epsilon-end 0.05 --learning-starts 10000 --train-sticky 0.25 --train-sticky-at frame \
  --eval-sticky 0.25 --total-steps 100000 --keep-clears --fresh-episodes 1 --sticky 0 --run-root $F2 --no-progress --json
# 2026-12-25, session 9: a new VM again (~/runs gone: ft-sticky lost at ~20 min, flag-1m-seed0's 100k checkpoint with
# it). ft-sticky reran from its start (done 06:22; its screens by hand, results/robust/COMMANDS.md). Next, the same
# fine-tune without sticky actions in training, keeping every evaluation's params (--keep-evals, at the commit given as
# this queue's first argument) for a snapshot ensemble of one lineage: the shipped agent and three ft-sticky snapshots
# as one mean-Q agent won 57 of 100 where the shipped agent alone wins 41.8 % of 1,000.
C10=$(tree "$1")
F3=~/runs/ft-plain
ft_plain() {  # ft_plain TOTAL: the fine-tune to TOTAL agent steps (the bench continues the run from its checkpoint)
  job ft-plain-$1 $C10 $F3/ft-plain-$1.json $F3/ft-plain.log \
    bin/bench.py learn --preset flag --seeds 0 --target-epsilon 0.05 --init-params $C10/models/ddqn-1-1.msgpack \
    --epsilon-start 0.05 --epsilon-end 0.05 --learning-starts 10000 --total-steps $1 --keep-clears --keep-evals \
    --fresh-episodes 1 --sticky 0 --run-root $F3 --no-progress --json
}
ft_plain 200000
# ft-plain's in-run rate rose over its last 100k (its last five evaluations 38 %, the last 70 %): on to 400k.
ft_plain 400000
# 2026-12-25, session 10 (the VM and ~/runs kept): its last params won 60 % / 33 % of 100 fresh at 400k, and its in-run
# rate still rose (210k-300k 35 %, 310k-400k 48 %): on to 600k, before the 1,000-episode finals.
ft_plain 600000
# 2026-12-25, session 10: the plain arm of fork-sticky (ft-plain's 600k checkpoint forked under per-frame sticky actions
# to 800k: 39 % / 20 % of 100): the same checkpoint on to 800k without them; a hard-linked copy of the 600k run dir
# stays in ~/runs/ft-plain-600k-linked for other forks.
ft_plain 800000
# 2026-12-25, session 11: the 800k last params won 46 % of 100 (seed 126), under the 60 % the rule written before the
# screens asked to go on to 1M (results/robust/COMMANDS.md 12:35): ft-plain stops at 800k and the CPU goes to issue 38,
# the paper's DQN (no target network) with the flag preset, seed 0, to 1,000,000 agent steps, evaluated every 10,000
# as flag-eval-seed0 (the DDQN run) was; every greedy clear kept. At e8e779b; SIGTERM'd at each session's end and
# resumed by rerunning this queue (the bench continues the run from its checkpoint).
F4=~/runs/issue38
C11=$(tree e8e779b)
job dqn-1m-seed0 $C11 $F4/dqn-seed0-1000000.json $F4/dqn-seed0.log \
  bin/bench.py learn --preset flag --variant dqn --seeds 0 --total-steps 1000000 --keep-clears \
  --fresh-episodes 1 --sticky 0 --run-root $F4/dqn --no-progress --json
# Then DDQN seed 1 at the same code (flag-eval-seed0, DDQN seed 0, ran at 4d286bd, whose runs are not bit-identical to
# today's after the first update): a second DDQN curve, and one that differs from the DQN run in the variant and the
# seed only; then the Nature DQN (dqn-target), seed 0, if the budget allows.
job ddqn-1m-seed1 $C11 $F4/ddqn-seed1-1000000.json $F4/ddqn-seed1.log \
  bin/bench.py learn --preset flag --variant ddqn --seeds 1 --total-steps 1000000 --keep-clears \
  --fresh-episodes 1 --sticky 0 --run-root $F4/ddqn --no-progress --json
job dqn-target-1m-seed0 $C11 $F4/dqn-target-seed0-1000000.json $F4/dqn-target-seed0.log \
  bin/bench.py learn --preset flag --variant dqn-target --seeds 0 --total-steps 1000000 --keep-clears \
  --fresh-episodes 1 --sticky 0 --run-root $F4/dqn-target --no-progress --json
echo "queue: all done"
exit 0
F1=~/runs/flag-1m
C8=$(tree e58cf51)
for T in 500000 1000000; do
  job flag-1m-$T-seed0 $C8 $F1/seed0-$T.json $F1/seed0.log \
    bin/bench.py learn --preset flag --seeds 0 --total-steps $T --keep-clears --run-root $F1 --no-progress --json
done
echo "queue: all done"
