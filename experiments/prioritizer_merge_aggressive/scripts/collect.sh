#!/bin/bash
# collect.sh DIR DEST: copy what is published of runs/DIR (git-ignored) into DEST (relative to
# the repository root): every evaluation JSON, and per network its resolved training config,
# done.json (training wall time and counts), learning curve and start/end times.
source "$(dirname "$0")/common.sh"
dir=$1; dest=$2
mkdir -p "$dest"
cp runs/"$dir"/*.json "$dest"/ 2>/dev/null
for run in runs/"$dir"/*/; do
  n=$(basename "$run")
  [ -f "$run/config.json" ] || continue
  cp "$run/config.json" "$dest/$n.config.json"
  [ -f "$run/done.json" ] && cp "$run/done.json" "$dest/$n.done.json"
  [ -f "$run/learning_curve.png" ] && cp "$run/learning_curve.png" "$dest/$n.learning_curve.png"
  [ -f "runs/$dir/$n.times" ] && cp "runs/$dir/$n.times" "$dest/$n.times.txt"
done
