#!/usr/bin/env bash
# Copy a run's logs (not its checkpoint or params) into the work tree's results/: sync.sh RUN_DIR DEST
set -euo pipefail
src=$1; dst=$2
mkdir -p "$dst"
for f in config.json episodes.csv evaluations.csv best.json clear.json evaluate.json; do
  [ -f "$src/$f" ] && cp "$src/$f" "$dst/"
done
echo "synced $src -> $dst"
