#!/usr/bin/env bash
# AV_S vs AV_E (both with the safety prioritizer) on the paper layout, merge, aggressive HVs:
# the standard profile (the authors' reward and termination), EPISODES training episodes per
# network, then 200 evaluation episodes each (results/train/MODE_sSEED.json).
# Resumable: run the same command again and every run continues from its last checkpoint;
# finished runs and evaluations are skipped.
#
#   experiments/paper_layout/train_av_s_vs_av_e.sh [SEEDS (default "0")] [EPISODES (default 1000)] [TAG KEY=VALUE...]
#
# With TAG and KEY=VALUE overrides (e.g. "w30 mission_weight=30 omega_crash=-63.64") the runs are
# named merge_aggressive_MODE_sSEED_TAG and the evaluations MODE_sSEED_TAG.json.
# MODES="AV_S" (default "AV_S AV_E") trains one arm only, e.g. to run the arms side by side.
set -euo pipefail
HERE="$(cd "$(dirname "$0")" && pwd)"
ROOT="$(cd "$HERE/../.." && pwd)"
PY="${PYTHON:-python}"
SEEDS="${1:-0}"
EPISODES="${2:-1000}"
TAG="${3:-}"
MODES="${MODES:-AV_S AV_E}"
SETS=()
for kv in "${@:4}"; do SETS+=(--set "$kv"); done
SUFFIX="${TAG:+_$TAG}"
OUT="$HERE/results/train"
cd "$ROOT"  # run folders are named relative to the checkout, so the results carry no machine path
RUNS="runs/paper_layout"
mkdir -p "$RUNS" "$OUT"
export PYTHONPATH="$ROOT${PYTHONPATH:+:$PYTHONPATH}"
for seed in $SEEDS; do
  for mode in $MODES; do
    run="$RUNS/merge_aggressive_${mode}_s${seed}${SUFFIX}"
    "$PY" -m socialdrive train --profile standard --out "$run" --no-progress \
      --set mode="$mode" --set seed="$seed" --set episodes="$EPISODES" --set threads=1 ${SETS[@]+"${SETS[@]}"}
    json="$OUT/${mode}_s${seed}${SUFFIX}.json"
    if [ ! -s "$json" ]; then
      "$PY" -m socialdrive evaluate --checkpoint "$run" --episodes 200 --seed 12345 --backend fast --json > "$json.tmp"
      mv "$json.tmp" "$json"
    fi
  done
done
