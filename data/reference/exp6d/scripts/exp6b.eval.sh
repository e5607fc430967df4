#!/bin/bash
# eval.sh NAME TH...: 200-episode evaluations on the fast backend (TH=default: the run's safe_th).
cd /work/main
D=runs/exp6b
name=$1; shift
for th in "$@"; do
  f=$D/$name.eval_th$th.json
  [ -s $f ] && continue
  if [ $th = default ]; then arg=""; else arg="--safe-th $th"; fi
  echo "$(date -u +%FT%TZ) eval start $name th=$th" >> $D/$name.times
  .venv/bin/socialdrive evaluate --checkpoint $D/$name --episodes 200 --backend fast --json $arg > $f.tmp 2>> $D/$name.log && mv $f.tmp $f
  echo "$(date -u +%FT%TZ) eval end $name th=$th" >> $D/$name.times
done
