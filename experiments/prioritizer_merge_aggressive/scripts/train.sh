#!/bin/bash
# train.sh DIR NAME [--set KEY=VALUE ...]: train the network runs/DIR/NAME with the settings of
# common.sh (a later --set overrides one of them). Resumable: rerun after any interruption and
# training goes on from its last checkpoint. Log runs/DIR/NAME.log, times runs/DIR/NAME.times.
source "$(dirname "$0")/common.sh"
dir=$1; name=$2; shift 2
D=runs/$dir
mkdir -p "$D"
stamp "train start $name" >> "$D/$name.times"
"$SOCIALDRIVE" train "${COMMON[@]}" "$@" --out "$D/$name" >> "$D/$name.log" 2>&1 \
  || { stamp "train FAILED $name" >> "$D/$name.times"; exit 1; }
stamp "train end $name" >> "$D/$name.times"
