#!/bin/bash
# Layers (a)-(d) at 4,096 paths, compiled microsteps, before/after alternating 4 times each.
PY=/work/main/.venv/bin/python; O=$(cd "$(dirname "$0")" && pwd)
for i in 1 2 3 4; do
  for side in before after; do
    dir=/work/base_wt; [ $side = after ] && dir=/work/main
    (cd $dir && PYTHONPATH=$dir $PY -m oversight_rl.bench sim --batch 4096 --threads 1 \
       --kernel-threads 2 --microstep compiled --repeats 5 \
       --json $O/alt_${side}_$i.json > $O/alt_${side}_$i.log 2>&1)
  done
done
