#!/bin/bash
# run.sh NAME --set mode=AV_S|AV_E: train runs/crash_weight/NAME with the settings of
# ../../prioritizer_merge_aggressive (scripts/common.sh) and the crash weight omega_crash = -50
# instead of -5, then evaluate it on the 200 episodes at its own safe_th. Resumable.
S="$(cd "$(dirname "$0")/../../prioritizer_merge_aggressive/scripts" && pwd)"
name=$1; shift
bash "$S/train.sh" crash_weight "$name" --set omega_crash=-50 "$@" && bash "$S/eval.sh" crash_weight "$name" default
