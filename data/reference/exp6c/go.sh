#!/bin/bash
# exp6c: exp6b with the crash weight scaled to the mission weight (omega_crash=-50), AV_S vs AV_E, both with the prioritizer.
cd /work/main
D=runs/exp6c
COMMON="--profile standard --set backend=fast --set episodes=1000 --set eps_decay_episodes=600 \
 --set updates_per_step=2 --set net_kernel_along=3 --set net_stride_along=2 --set mu=0 --set omega_crash=-50 --no-progress"
name=$1; shift
echo "$(date -u +%FT%TZ) train start" >> $D/$name.times
.venv/bin/socialdrive train $COMMON "$@" --out $D/$name >> $D/$name.log 2>&1 || exit 1
echo "$(date -u +%FT%TZ) train end" >> $D/$name.times
f=$D/$name.eval_thdefault.json
[ -s $f ] || { .venv/bin/socialdrive evaluate --checkpoint $D/$name --episodes 200 --backend fast --json > $f.tmp 2>> $D/$name.log && mv $f.tmp $f; }
echo "$(date -u +%FT%TZ) eval end" >> $D/$name.times
