#!/bin/bash
# Copy the evaluation JSONs, training summaries and learning curves of exp6b/d/e/f/g from runs/
# (git-ignored) into data/reference/exp6d/results/.
cd "$(dirname "$0")/../../../.."
OUT=data/reference/exp6d/results
for exp in exp6b exp6d exp6e exp6f exp6g exp6h; do
  mkdir -p $OUT/$exp
  cp runs/$exp/*.json $OUT/$exp/ 2>/dev/null
  for run in runs/$exp/*/; do
    n=$(basename $run)
    [ -f $run/config.json ] || continue
    cp $run/config.json $OUT/$exp/$n.config.json
    [ -f $run/done.json ] && cp $run/done.json $OUT/$exp/$n.done.json
    [ -f $run/learning_curve.png ] && cp $run/learning_curve.png $OUT/$exp/$n.learning_curve.png
  done
done
cp runs/exp6d/diag.py data/reference/exp6d/scripts/diag.py
