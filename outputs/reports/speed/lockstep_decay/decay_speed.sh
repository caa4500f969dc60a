#!/bin/bash
# The shared decay row: env layers before (HEAD b41d338) and after (working tree), same window.
PY=/work/main/.venv/bin/python; O=/work/runs/speed4
for i in 1 2; do
  for side in before after; do
    dir=/tmp/head_wt; [ $side = after ] && dir=/work/main
    (cd $dir && $PY -m oversight_rl.bench sim --batch 4096 --threads 1 --kernel-threads 2 \
       --microstep compiled --repeats 3 > $O/${side}_$i.log 2>&1)
  done
done
