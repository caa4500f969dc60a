#!/bin/bash
# threads=auto and OpenMP's wait policy: before (0f7145a, spinning workers) and after (HEAD,
# OMP_WAIT_POLICY=PASSIVE by default), alone and side by side, on the idle 2-core machine.
set -u
PY=/work/main/.venv/bin/python; O=/work/runs/speed3; export WANDB_MODE=offline
unset OMP_WAIT_POLICY
tr() {  # tr CODE_DIR NAME THREADS: bench train, 3 rounds
  (cd $1 && $PY -m oversight_rl.bench train --rounds 3 --threads $3 --json $O/$2.json > $O/$2.log 2>&1)
}
A=/work/main; B=/tmp/before_0f7145a
date -u +"start %F %T" > $O/when.txt
# alone
tr $A after_alone_t1 1
tr $A after_alone_auto auto
tr $B before_alone_t2 2
# two trainings side by side
tr $A after_pair_t1_a 1 & tr $A after_pair_t1_b 1 & wait
tr $A after_pair_auto_a auto & tr $A after_pair_auto_b auto & wait
tr $B before_pair_t2_a 2 & tr $B before_pair_t2_b 2 & wait
# a 2-thread training beside a 1-thread one
tr $A after_mixed_auto auto & tr $A after_mixed_t1 1 & wait
tr $B before_mixed_t2 2 & tr $B before_mixed_t1 1 & wait
# evaluation command, pure AI, 4,096 paths
for m in eager compiled; do for t in 1 auto; do
  (cd $A && /usr/bin/time -f "%e s wall" $PY -m oversight_rl.evaluate policy=pure_ai eval.paths=4096 \
     eval.progress=false threads=$t env.microstep=$m hydra.run.dir=$O/eval_${m}_t$t > $O/eval_${m}_t$t.log 2>&1)
done; done
# raw simulator and env layers, compiled, 4,096 paths
(cd $A && $PY -m oversight_rl.bench sim --batch 4096 --threads auto --microstep compiled --json $O/after_sim_auto.json > $O/after_sim_auto.log 2>&1)
(cd $A && $PY -m oversight_rl.bench sim --batch 4096 --threads 1 --kernel-threads 2 --microstep compiled --json $O/after_sim_t1k2.json > $O/after_sim_t1k2.log 2>&1)
(cd $A && $PY $O/update_floor.py 1 > $O/floor_t1.log 2>&1; $PY $O/update_floor.py auto > $O/floor_auto.log 2>&1; $PY $O/gemm.py 1 > $O/gemm_t1.log 2>&1)
date -u +"end %F %T" >> $O/when.txt
