#!/bin/bash
# train_eval.sh VARIANT NAME [--set KEY=VALUE ...]: train runs/altruism_vs_egoism/VARIANT/NAME
# (git-ignored) with the settings of ../../prioritizer_merge_aggressive (scripts/common.sh; a
# later --set overrides one of them) and evaluate it on the same 200 episodes at the run's
# safe_th, at 2.5 s and with the sequential prioritizer. Resumable: rerun after any interruption;
# finished evaluations are skipped. The variants (results/VARIANT):
#   seeds                NAME --set mode=AV_S|AV_E --set seed=1|2          (more seeds)
#   social_speed_offset  NAME --set mode=AV_S --set social_speed_offset=1
#   episodes_2000        NAME --set mode=AV_S|AV_E --set episodes=2000
#                        (first: cp -r runs/prioritizer_merge_aggressive/NAME runs/altruism_vs_egoism/episodes_2000/)
#   urgent_merge         NAME --set mode=AV_S|AV_E --set urgent_merge_distance=60 --set urgent_merge_braking=30
#   mission_weight       NAME --set mode=AV_S --set mission_weight=10|30 [--set seed=1|2]
S="$(cd "$(dirname "$0")/../../prioritizer_merge_aggressive/scripts" && pwd)"
variant=$1; name=$2; shift 2
bash "$S/train.sh" "altruism_vs_egoism/$variant" "$name" "$@" \
  && bash "$S/eval.sh" "altruism_vs_egoism/$variant" "$name" default 2.5 seq
