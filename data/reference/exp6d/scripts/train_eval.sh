#!/bin/bash
# Train one network of the issue 6 experiments and evaluate it on the same 200 episodes
# (safe_th of the run, 2.5 s, and the sequential prioritizer). Resumable: rerun after any
# interruption; finished evaluations are skipped. Writes runs/EXP/NAME (git-ignored).
# Usage: train_eval.sh EXP NAME [--set key=value ...]   (a later --set overrides an earlier one)
#   exp6d  NAME --set mode=AV_S|AV_E --set seed=1|2                     (more seeds of exp6b)
#   exp6e  NAME --set mode=AV_S --set social_speed_offset=1
#   exp6f  NAME --set mode=AV_S|AV_E --set episodes=2000  (after: cp -r runs/exp6b/NAME runs/exp6f/)
#   exp6g  NAME --set mode=AV_S|AV_E --set urgent_merge_distance=60 --set urgent_merge_braking=30
#   exp6h  NAME --set mode=AV_S --set mission_weight=10|30 [--set seed=1|2]
cd "$(dirname "$0")/../../../.."
exp=$1; name=$2; shift 2
D=runs/$exp
mkdir -p $D
COMMON="--profile standard --set backend=fast --set episodes=1000 --set eps_decay_episodes=600 \
 --set updates_per_step=2 --set net_kernel_along=3 --set net_stride_along=2 --set mu=0 --no-progress"
echo "$(date -u +%FT%TZ) train start" >> $D/$name.times
.venv/bin/socialdrive train $COMMON "$@" --out $D/$name >> $D/$name.log 2>&1 || exit 1
echo "$(date -u +%FT%TZ) train end" >> $D/$name.times
for tag in thdefault th2.5 seq; do
  f=$D/$name.eval_$tag.json
  case $tag in thdefault) arg="";; th2.5) arg="--safe-th 2.5";; seq) arg="--safety-coordination sequential";; esac
  [ -s $f ] || { .venv/bin/socialdrive evaluate --checkpoint $D/$name --episodes 200 --backend fast --json $arg \
                 > $f.tmp 2>> $D/$name.log && mv $f.tmp $f; }
done
echo "$(date -u +%FT%TZ) eval end" >> $D/$name.times
