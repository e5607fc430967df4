#!/bin/bash
# exp6g: exp6b with the urgent merge (the merger forces in within 60 m of the ramp end, accepting a follower braking up to 30 m/s^2).
cd /work/main
D=runs/exp6g
COMMON="--profile standard --set backend=fast --set episodes=1000 --set eps_decay_episodes=600 \
 --set updates_per_step=2 --set net_kernel_along=3 --set net_stride_along=2 --set mu=0 --set urgent_merge_distance=60 --set urgent_merge_braking=30 --no-progress"
name=$1; shift
echo "$(date -u +%FT%TZ) train start" >> $D/$name.times
.venv/bin/socialdrive train $COMMON "$@" --out $D/$name >> $D/$name.log 2>&1 || exit 1
echo "$(date -u +%FT%TZ) train end" >> $D/$name.times
for th in default 2.5; do
  f=$D/$name.eval_th$th.json
  if [ $th = default ]; then arg=""; else arg="--safe-th $th"; fi
  [ -s $f ] || { .venv/bin/socialdrive evaluate --checkpoint $D/$name --episodes 200 --backend fast --json $arg > $f.tmp 2>> $D/$name.log && mv $f.tmp $f; }
done
f=$D/$name.eval_seq.json
[ -s $f ] || { .venv/bin/socialdrive evaluate --checkpoint $D/$name --episodes 200 --backend fast --json --safety-coordination sequential > $f.tmp 2>> $D/$name.log && mv $f.tmp $f; }
echo "$(date -u +%FT%TZ) eval end" >> $D/$name.times
