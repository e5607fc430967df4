#!/bin/bash
# Two chains, at most two training processes at once:
#   chain 1: AV_S+prio train -> (wait for chain 2's AV_E) -> evals of AV_S (th default, 0) and AV_E
#   chain 2: AV_E+prio train -> AV_S no-prio train -> its eval
cd /work/main
D=runs/exp6b
( bash $D/run.sh avs_prio --set mode=AV_S && bash $D/eval.sh avs_prio default 0
  while [ ! -e $D/ave_prio/done.json ]; do sleep 10; done; bash $D/eval.sh ave_prio default 0 ) &
( bash $D/run.sh ave_prio --set mode=AV_E && bash $D/run.sh avs_noprio --set mode=AV_S --set safe_th=0 \
  && bash $D/eval.sh avs_noprio default ) &
wait
echo "$(date -u +%FT%TZ) all done" >> $D/all.times
