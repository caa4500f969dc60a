#!/usr/bin/env bash
# Idle-machine speed figures, before (ffb0985, /work/study_wt) and after (HEAD) in one window:
# the trainings are paused (SIGSTOP) for the window and continued afterwards (SIGCONT).
out=/work/runs/speed2; mkdir -p $out
py=/work/main/.venv/bin/python
rm -rf /tmp/speed_wt; git -C /work/main worktree prune
git -C /work/main worktree add --detach /tmp/speed_wt HEAD >/dev/null 2>&1
{
echo "== $(date -u) after = $(git -C /tmp/speed_wt rev-parse --short HEAD), before = $(git -C /work/study_wt rev-parse --short HEAD)"
uptime
cd /tmp/speed_wt
echo "== yardstick 4096"; $py /work/shared/bench/compiled_yardstick.py 4096
echo "== yardstick 1024"; $py /work/shared/bench/compiled_yardstick.py 1024
echo "== AFTER bench sim, threads 1, kernel threads 2"
$py -m oversight_rl.bench sim --batch 1024 4096 --threads 1 --kernel-threads 2 --microstep eager compiled --json $out/after_sim_t1_k2.json
echo "== AFTER bench sim, threads 1, kernel threads 1 (4096)"
$py -m oversight_rl.bench sim --batch 4096 --threads 1 --microstep compiled --json $out/after_sim_t1_k1.json
cd /work/study_wt
echo "== BEFORE bench sim, threads 1"
$py -m oversight_rl.bench sim --batch 1024 4096 --threads 1 --microstep eager compiled --json $out/before_sim_t1.json
echo "== BEFORE bench sim, threads 2 (4096)"
$py -m oversight_rl.bench sim --batch 4096 --threads 2 --microstep compiled --json $out/before_sim_t2.json
cd /tmp/speed_wt
echo "== yardstick 4096 again"; $py /work/shared/bench/compiled_yardstick.py 4096
for m in eager compiled; do
  echo "== AFTER evaluate pure_ai 4096 paths, $m, threads 1 kernel 2"
  /usr/bin/time -f "wall %e s (imports included)" $py -m oversight_rl.evaluate policy=pure_ai eval.paths=4096 eval.progress=false threads=1 kernel_threads=2 env.microstep=$m hydra.run.dir=$out/after_evaluate_$m
done
cd /work/study_wt
echo "== BEFORE evaluate pure_ai 4096 paths, compiled, threads 1"
/usr/bin/time -f "wall %e s (imports included)" $py -m oversight_rl.evaluate policy=pure_ai eval.paths=4096 eval.progress=false threads=1 env.microstep=compiled hydra.run.dir=$out/before_evaluate_compiled
cd /tmp/speed_wt
echo "== AFTER bench train hawkes_ppo, compiled, threads 1 kernel 2"
$py -m oversight_rl.bench train --rounds 3 --threads 1 --json $out/after_train_ppo_compiled_k2.json algo=hawkes_ppo env.microstep=compiled kernel_threads=2
echo "== AFTER bench train hawkes_ppo, eager, threads 1"
$py -m oversight_rl.bench train --rounds 3 --threads 1 --json $out/after_train_ppo_eager.json algo=hawkes_ppo
echo "== AFTER bench train hawkes_ppo, compiled, threads 2"
$py -m oversight_rl.bench train --rounds 3 --threads 2 --json $out/after_train_ppo_compiled_t2.json algo=hawkes_ppo env.microstep=compiled
echo "== $(date -u) done"
} 2>&1 | grep -v "^USDT" > $out/speed.log
