#!/bin/bash
# Test-time sequential safety coordination on the trained networks (same 200 episodes).
cd /work/main
for run in "$@"; do
  f=$run.eval_seq.json
  [ -s $f ] || { .venv/bin/socialdrive evaluate --checkpoint $run --episodes 200 --backend fast --json --safety-coordination sequential > $f.tmp 2>> $run.seq.log && mv $f.tmp $f; }
done
