#!/usr/bin/env bash
# second short pause: the after-code with two torch threads (kernel as torch), idle
out=/work/runs/speed2; py=/work/main/.venv/bin/python
pids=$(pgrep -f "oversight_rl.train --multirun|popen_loky_posix")
kill -STOP $pids; date +%s > /work/runs/pause2.start; sleep 2
cd /tmp/speed_wt
{
echo "== $(date -u) after = $(git rev-parse --short HEAD), paused: $(echo $pids)"
echo "== AFTER bench sim, threads 2 (kernel as torch: 2)"
$py -m oversight_rl.bench sim --batch 1024 4096 --threads 2 --microstep compiled --profile-decisions 2 --json $out/after_sim_t2.json
echo "== AFTER evaluate pure_ai 4096 paths, compiled, threads 2"
/usr/bin/time -f "wall %e s (imports included)" $py -m oversight_rl.evaluate policy=pure_ai eval.paths=4096 eval.progress=false threads=2 env.microstep=compiled hydra.run.dir=$out/after_evaluate_compiled_t2
echo "== yardstick 4096"; $py /work/shared/bench/compiled_yardstick.py 4096
echo "== $(date -u) done"
} 2>&1 | grep -v "^USDT" > $out/speed_t2.log
date +%s > /work/runs/pause2.end
kill -CONT $pids
