#!/bin/bash
# exp6e: exp6b (mu=0, standard profile, 1000 episodes, fast backend) with the others' speed metric
# as a deficit (social_speed_offset=1): AV_S + prioritizer; evaluated on the same 200 episodes.
# Usage: go.sh NAME --set mode=AV_S --set seed=0   (resumable). CODE: the source tree to run.
CODE=${CODE:-/work/main}
cd $CODE
D=/work/main/runs/exp6e
COMMON="--profile standard --set backend=fast --set episodes=1000 --set eps_decay_episodes=600 \
 --set updates_per_step=2 --set net_kernel_along=3 --set net_stride_along=2 --set mu=0 --set social_speed_offset=1 --no-progress"
name=$1; shift
export PYTHONPATH=$CODE
echo "$(date -u +%FT%TZ) train start" >> $D/$name.times
/work/main/.venv/bin/socialdrive train $COMMON "$@" --out $D/$name >> $D/$name.log 2>&1 || exit 1
echo "$(date -u +%FT%TZ) train end" >> $D/$name.times
for th in default 2.5; do
  f=$D/$name.eval_th$th.json
  if [ $th = default ]; then arg=""; else arg="--safe-th $th"; fi
  [ -s $f ] || { /work/main/.venv/bin/socialdrive evaluate --checkpoint $D/$name --episodes 200 --backend fast --json $arg > $f.tmp 2>> $D/$name.log && mv $f.tmp $f; }
done
echo "$(date -u +%FT%TZ) eval end" >> $D/$name.times
