#!/bin/bash
# exp6d: exp6b (mu=0, standard profile, 1000 episodes, fast backend) repeated with seeds 1 and 2,
# AV_S and AV_E with the prioritizer (safe_th 1.5), each evaluated on the same 200 episodes.
# Usage: go.sh NAME --set mode=AV_S --set seed=1   (resumable: train resumes, finished evals are skipped)
cd /work/main
D=runs/exp6d
COMMON="--profile standard --set backend=fast --set episodes=1000 --set eps_decay_episodes=600 \
 --set updates_per_step=2 --set net_kernel_along=3 --set net_stride_along=2 --set mu=0 --no-progress"
name=$1; shift
echo "$(date -u +%FT%TZ) train start" >> $D/$name.times
.venv/bin/socialdrive train $COMMON "$@" --out $D/$name >> $D/$name.log 2>&1 || exit 1
echo "$(date -u +%FT%TZ) train end" >> $D/$name.times
for th in default 2.5; do
  f=$D/$name.eval_th$th.json
  if [ $th = default ]; then arg=""; else arg="--safe-th $th"; fi
  [ -s $f ] || { .venv/bin/socialdrive evaluate --checkpoint $D/$name --episodes 200 --backend fast --json $arg > $f.tmp 2>> $D/$name.log && mv $f.tmp $f; }
done
echo "$(date -u +%FT%TZ) eval end" >> $D/$name.times
