#!/bin/bash
# The whole experiment: three trainings and their evaluations, the IDM-autopilot baseline, then
# the copy into ../results and the table. Two chains, at most two training processes at once:
#   chain 1: AV_S+prio train -> its evals -> (wait for chain 2's AV_E) -> AV_E's evals
#   chain 2: AV_E+prio train -> AV_S no-prio train -> its eval
# Resumable: rerun after any interruption.
HERE="$(cd "$(dirname "$0")" && pwd)"
source "$HERE/common.sh"
X=prioritizer_merge_aggressive
D=runs/$X
mkdir -p "$D"
[ -s "$D/autopilot.json" ] || { "$SOCIALDRIVE" simulate --scenario merge --behavior aggressive --episodes 200 --json \
  > "$D/autopilot.json.tmp" && mv "$D/autopilot.json.tmp" "$D/autopilot.json"; }
( bash "$HERE/train.sh" $X avs_prio --set mode=AV_S && bash "$HERE/eval.sh" $X avs_prio default 0 3 2 2.5
  while [ ! -e "$D/ave_prio/done.json" ]; do sleep 10; done
  bash "$HERE/eval.sh" $X ave_prio default 0 3 2 2.5 ) &
( bash "$HERE/train.sh" $X ave_prio --set mode=AV_E \
  && bash "$HERE/train.sh" $X avs_noprio --set mode=AV_S --set safe_th=0 && bash "$HERE/eval.sh" $X avs_noprio default ) &
wait
stamp "all done" >> "$D/all.times"
bash "$HERE/collect.sh" $X experiments/$X/results
"$PYTHON" "$HERE/summary.py" "$D"
