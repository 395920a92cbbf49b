#!/usr/bin/env bash
# Keep every greedy clear's and every checkpoint's params of a run (the run itself keeps only the latest):
# snapwatch.sh RUN_DIR DEST ; copies clear.msgpack as clear-STEP.msgpack, each checkpoint's acting params as acting-STEP.msgpack.
src=$1; dst=$2; mkdir -p "$dst"
while true; do
  if [ -f "$src/clear.json" ]; then
    s=$(python3 -c "import json;print(json.load(open('$src/clear.json'))['agent_steps'])" 2>/dev/null)
    [ -n "$s" ] && [ ! -f "$dst/clear-$s.msgpack" ] && sleep 5 && cp "$src/clear.msgpack" "$dst/clear-$s.msgpack.part" && cp "$src/clear.json" "$dst/clear-$s.json" && mv "$dst/clear-$s.msgpack.part" "$dst/clear-$s.msgpack" && echo "$(date -u +%H:%M) clear $s"
  fi
  d=$(ls -d "$src"/checkpoint/step-* 2>/dev/null | tail -1); s=${d##*step-}; s=$((10#${s:-0}))
  [ -n "$d" ] && [ ! -f "$dst/acting-$s.msgpack" ] && sleep 20 && cp "$d/acting.msgpack" "$dst/acting-$s.msgpack" && echo "$(date -u +%H:%M) acting $s"
  sleep 30
done
