#!/bin/bash
# The standard report's merge/conservative AV_S network (200 training episodes, shipped under
# data/reference/standard_dense/runs/feaa8b1a0a62) against the same training with AV target speeds
# down to 0 m/s; both evaluated on the same 200 episodes (evaluation seed 12345). Writes
# runs/scenario_options/ (git-ignored; resumable), then copies the results to ../results.
ROOT="$(cd "$(dirname "$0")/../../.." && pwd)"
cd "$ROOT" || exit 1
SOCIALDRIVE="$ROOT/.venv/bin/socialdrive"   # the checkout's virtualenv, else socialdrive on PATH
[ -x "$SOCIALDRIVE" ] || SOCIALDRIVE=socialdrive
D=runs/scenario_options; mkdir -p $D
SET=(--set behavior=conservative --set episodes=200 --set eps_decay_episodes=150 --set prefill_episodes=20)
f=$D/default.eval.json
[ -s $f ] || { "$SOCIALDRIVE" evaluate --checkpoint data/reference/standard_dense/runs/feaa8b1a0a62 --episodes 200 --seed 12345 --backend fast --json \
  > $f.tmp 2>> $D/default.log && mv $f.tmp $f; } || exit 1
echo "$(date -u +%FT%TZ) train start" >> $D/wide.times
"$SOCIALDRIVE" train --profile standard "${SET[@]}" --set av_target_speeds=0,5,10,15,20,25,30 --out $D/wide --no-progress \
  >> $D/wide.log 2>&1 || exit 1
echo "$(date -u +%FT%TZ) train end" >> $D/wide.times
f=$D/wide.eval.json
[ -s $f ] || { "$SOCIALDRIVE" evaluate --checkpoint $D/wide --episodes 200 --seed 12345 --backend fast --json \
  > $f.tmp 2>> $D/wide.log && mv $f.tmp $f; } || exit 1
R=experiments/scenario_options/results
cp $D/default.eval.json $D/wide.eval.json $R/
cp $D/wide/config.json $R/wide.config.json
cp $D/wide/learning_curve.png $R/wide.learning_curve.png
