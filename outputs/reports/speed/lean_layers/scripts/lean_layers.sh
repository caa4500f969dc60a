#!/bin/bash
# Lean env layers: before (b8f6b13, a worktree) and after (the working tree), alternating, on the
# idle machine, with the compiled yardstick in the same window. Output: this script's folder.
PY=/work/main/.venv/bin/python; O=$(cd "$(dirname "$0")" && pwd)
YARD=/work/shared/bench/compiled_yardstick.py
for i in 1 2; do
  $PY $YARD 4096 > $O/yardstick_4096_$i.log 2>&1
  $PY $YARD 1024 > $O/yardstick_1024_$i.log 2>&1
  for side in before after; do
    dir=/work/base_wt; [ $side = after ] && dir=/work/main
    (cd $dir && PYTHONPATH=$dir $PY -m oversight_rl.bench sim --batch 1024 4096 --threads 1 \
       --kernel-threads 2 --microstep eager compiled --repeats 3 \
       --json $O/${side}_sim_$i.json > $O/${side}_sim_$i.log 2>&1)
    for micro in eager compiled; do
      t0=$(date +%s.%N)
      (cd $dir && PYTHONPATH=$dir $PY -m oversight_rl.evaluate policy=pure_ai eval.paths=4096 \
         env.microstep=$micro eval.progress=false hydra.run.dir=/tmp/lean_eval/${side}_${micro}_$i \
         > /dev/null 2>&1)
      t1=$(date +%s.%N)
      echo "$side $micro $i: command $(echo "$t1 - $t0" | bc) s, run_info wall_time_s $(python3 -c "import json; d=json.load(open('/tmp/lean_eval/${side}_${micro}_$i/run_info.json')); print(d.get('wall_time_s'))")" >> $O/evaluate_wall.txt
    done
  done
done
for i in 1 2 3; do  # the imports alone, for the command's time past them
  t0=$(date +%s.%N); (cd /work/main && $PY -c "import oversight_rl.evaluate, oversight_rl.analysis.baselines"); t1=$(date +%s.%N)
  echo "imports $i: $(echo "$t1 - $t0" | bc) s" >> $O/evaluate_wall.txt
done
