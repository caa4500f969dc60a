#!/usr/bin/env bash
out=/work/runs/speed2; py=/work/main/.venv/bin/python
pids=$(pgrep -f "oversight_rl.train --multirun|popen_loky_posix")
kill -STOP $pids; date +%s > /work/runs/pause3.start; sleep 2
cd /tmp/speed_wt
{
echo "== $(date -u) after = $(git rev-parse --short HEAD), paused: $(echo $pids)"
echo "== AFTER bench sim, threads 2, OMP_WAIT_POLICY=PASSIVE"
OMP_WAIT_POLICY=PASSIVE $py -m oversight_rl.bench sim --batch 4096 --threads 2 --microstep compiled --profile-decisions 2 --json $out/after_sim_t2_passive.json
echo "== AFTER bench sim, threads 1 kernel 2, OMP_WAIT_POLICY=PASSIVE"
OMP_WAIT_POLICY=PASSIVE $py -m oversight_rl.bench sim --batch 4096 --threads 1 --kernel-threads 2 --microstep compiled --profile-decisions 2 --json $out/after_sim_t1k2_passive.json
echo "== $(date -u) done"
} 2>&1 | grep -v "^USDT" > $out/speed_passive.log
date +%s > /work/runs/pause3.end
kill -CONT $pids
