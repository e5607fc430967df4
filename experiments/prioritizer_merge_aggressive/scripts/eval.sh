#!/bin/bash
# eval.sh DIR NAME TAG...: evaluate runs/DIR/NAME on the same 200 episodes (evaluation seed
# 12345) on the fast backend, once per TAG, into runs/DIR/NAME.eval_<tag>.json:
#   default  the run's own safe_th              -> NAME.eval_thdefault.json
#   SECONDS  the prioritizer at safe_th SECONDS -> NAME.eval_thSECONDS.json (0: no prioritizer)
#   seq      sequential safety coordination     -> NAME.eval_seq.json
# Finished evaluations are skipped, so a rerun does only what is missing.
source "$(dirname "$0")/common.sh"
dir=$1; name=$2; shift 2
D=runs/$dir
for tag in "$@"; do
  case $tag in
    default) f=$D/$name.eval_thdefault.json; arg=() ;;
    seq)     f=$D/$name.eval_seq.json;       arg=(--safety-coordination sequential) ;;
    *)       f=$D/$name.eval_th$tag.json;    arg=(--safe-th "$tag") ;;
  esac
  [ -s "$f" ] && continue
  stamp "eval start $name $tag" >> "$D/$name.times"
  "$SOCIALDRIVE" evaluate --checkpoint "$D/$name" --episodes 200 --seed 12345 --backend fast --json "${arg[@]}" \
    > "$f.tmp" 2>> "$D/$name.log" && mv "$f.tmp" "$f" || exit 1
  stamp "eval end $name $tag" >> "$D/$name.times"
done
