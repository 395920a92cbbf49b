#!/usr/bin/env bash
# Issue 37's long runs, one at a time, in order; each resumable by rerunning this queue.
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
# 2026-12-21 12:2x: a new VM (~/runs gone): demo-1m-seed0 is lost at 768,202 (its logs in demo-1m-seed0/).
C2=~/runs/code-eb3b2a2  # a detached worktree of eb3b2a2 (issue 36's house with issue 37's levers)
# Go-Explore's robustification recipe on the demo preset: sticky actions in training (Machado et al. 2018)
# and perturbed demonstration starts; compared with demo-1m-seed0's evaluations at the same agent steps.
job robust-a-500k-seed0 $C2 ~/runs/robust-a/seed0-500k.json ~/runs/robust-a/seed0.log \
  bin/bench.py learn --preset demo --seeds 0 --total-steps 500000 --train-sticky 0.25 --backward-noise 8 \
  --keep-clears --run-root ~/runs/robust-a --no-progress --json
# 2026-12-21 18:3x: the untried levers together, from scratch, same seed and budget as robust-a: the demonstration
# annealed away after the first greedy clear (share and margin to 0 over 100k agent steps, so that off the path the
# TD target decides) and DrQ's random shift (Kostrikov et al. 2021), beside robust-a's sticky training and noisy starts.
# 2026-12-21 20:2x: robust-b stopped for good at 134,336 agent steps: no greedy clear by 130k (robust-a's first at 25k),
# its flags from the curriculum's starts falling to 1 in its last 300 episodes (robust-a 12-16): the shift held it back,
# and the anneal never began (it waits for the first greedy clear). Kept in ~/runs/robust-b, not resumed:
# job robust-b-500k-seed0 $C2 ~/runs/robust-b/seed0-500k.json ~/runs/robust-b/seed0.log \
#   bin/bench.py learn --preset demo --seeds 0 --total-steps 500000 --train-sticky 0.25 --backward-noise 8 \
#   --demo-anneal 100000 --augment-shift 4 --keep-clears --run-root ~/runs/robust-b --no-progress --json
# robust-c: robust-a's recipe with the demonstration annealed away after the first greedy clear (share and margin to
# 0 over 100k agent steps), no shift: the anneal alone against robust-a, same seed and budget.
# 2026-12-21 21:5x: robust-c stopped at ~150k: over 95k-150k (after the anneal, which ran 25k-125k) it won 0 of 120
# in-run episodes with no greedy clear, robust-a 15 and 9 at the same steps: the demonstration's removal collapsed the
# policy (a negative lead). Kept in ~/runs/robust-c (checkpointed), not resumed:
# job robust-c-500k-seed0 $C2 ~/runs/robust-c/seed0-500k.json ~/runs/robust-c/seed0.log \
#   bin/bench.py learn --preset demo --seeds 0 --total-steps 500000 --train-sticky 0.25 --backward-noise 8 \
#   --demo-anneal 100000 --keep-clears --run-root ~/runs/robust-c --no-progress --json
# Pure RL (the flag preset, as flag-eval-seed0: 300k, then continued to 500k and 1M, beta pinned to 300k) trained
# under the evaluations' own sticky actions (Machado et al.: every frame, p = 0.25; --train-sticky-at frame).
C3=~/runs/code-105b148  # a detached worktree of 105b148 (sticky training at the frame)
for T in 300000 500000 1000000; do
  job flag-fsticky-$T-seed0 $C3 ~/runs/flag-fsticky/seed0-$T.json ~/runs/flag-fsticky/seed0.log \
    bin/bench.py learn --preset flag --seeds 0 --total-steps $T --train-sticky 0.25 --train-sticky-at frame \
    --keep-clears --run-root ~/runs/flag-fsticky --no-progress --json
done
echo "queue: all done"
