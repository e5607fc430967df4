#!/usr/bin/env bash
# The outputs a restructuring must not change, written into OUT (one file per command):
# simulate on merge and exit for every layout and start rule, classify, evaluate on a shipped network,
# validate-backends --json, and a smoke training's metrics.csv (wall-time columns dropped).
#
#   experiments/same_numbers/snapshot.sh OUT        # then: diff -r OUT_BEFORE OUT_AFTER
set -euo pipefail
OUT="${1:?usage: snapshot.sh OUT}"
mkdir -p "$OUT"
ROOT="$(cd "$(dirname "$0")/../.." && pwd)"
SD="${SOCIALDRIVE:-$ROOT/.venv/bin/socialdrive}"
PY="${PYTHON:-$ROOT/.venv/bin/python}"
strip() { "$PY" -c 'import json,sys; d=json.load(sys.stdin); [d.pop(k, None) for k in ("seconds","wall_s")]; print(json.dumps(d, sort_keys=True, indent=1))'; }
for scen in merge exit; do
  for spec in "dense:" "paper:equilibrium" "paper:platoon" "paper:mixed"; do
    layout=${spec%%:*}; traffic=${spec#*:}
    args=(--scenario "$scen" --behavior aggressive --episodes 30 --seed 3 --layout "$layout" --json)
    [ -n "$traffic" ] && args+=(--traffic "$traffic")
    for pol in idle idm guide; do
      "$SD" simulate "${args[@]}" --av-policy "$pol" 2>/dev/null | strip > "$OUT/simulate_${scen}_${layout}_${traffic:-slots}_${pol}.json"
    done
  done
done
"$SD" simulate --scenario merge --behavior mixed --traffic mixed --driver-spread 0.1 --speed-floor 0 --episodes 30 \
  --seed 4 --json 2>/dev/null | strip > "$OUT/simulate_merge_mixed_spread.json"
"$SD" evaluate --checkpoint "$ROOT/data/reference/standard/runs/68d43023093b" --scenario merge --behavior aggressive \
  --episodes 40 --seed 10000 --json 2>/dev/null | "$PY" -c 'import json,sys; d=json.load(sys.stdin); d.pop("checkpoint"); print(json.dumps(d, sort_keys=True, indent=1))' > "$OUT/evaluate_shipped.json"
"$SD" classify --params '{"time_headway": 0.5, "max_accel": 6.0}' --scenario merge --json 2>/dev/null > "$OUT/classify.json"
"$SD" classify --params '{"time_headway": 2.0, "politeness": 0.8}' --scenario exit --json 2>/dev/null > "$OUT/classify_exit.json"
"$SD" validate-backends --episodes 3 --json --no-sle 2>/dev/null | strip > "$OUT/validate_backends.json"
rm -rf "$OUT/smoke"
"$SD" train --profile smoke --out "$OUT/smoke" --no-progress --set episodes=12 > /dev/null 2>&1
"$PY" -c 'import pandas as pd,sys; d=pd.read_csv(sys.argv[1]); d.drop(columns=[c for c in d if "wall" in c]).to_csv(sys.argv[2], index=False)' \
  "$OUT/smoke/metrics.csv" "$OUT/smoke_metrics.csv"
rm -rf "$OUT/smoke"
echo "wrote $(ls "$OUT" | wc -l) files to $OUT"
