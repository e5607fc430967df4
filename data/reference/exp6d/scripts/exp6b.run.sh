#!/bin/bash
# exp6b (issue 6 must-show, second try): merge/aggressive on the fast backend (validated against
# highway-env), AV_S+prioritizer vs AV_E+prioritizer vs AV_S without prioritizer.
# Reward change vs exp6: mu=0, so the mission reward w/d^mu is the full mission weight for every
# AV that perceives the accomplished merge (with mu=1 it was 100/d ~ 2-5, 25x smaller than the
# social speed terms per episode; see reward_scale.py). Everything else is the standard profile.
# Usage: run.sh NAME [--set ...]   (train, then the 200-episode evaluations). Rerun after any
# interruption: train resumes from its checkpoint, finished evaluations are skipped.
cd /work/main
D=runs/exp6b
COMMON="--profile standard --set backend=fast --set episodes=${EPISODES:-1000} --set eps_decay_episodes=600 \
 --set updates_per_step=2 --set net_kernel_along=3 --set net_stride_along=2 --set mu=0 --no-progress"
name=$1; shift
out=$D/$name
echo "$(date -u +%FT%TZ) train start $name" >> $D/$name.times
.venv/bin/socialdrive train $COMMON "$@" --out $out >> $D/$name.log 2>&1 || { echo "$(date -u +%FT%TZ) train FAILED" >> $D/$name.times; exit 1; }
echo "$(date -u +%FT%TZ) train end $name" >> $D/$name.times
