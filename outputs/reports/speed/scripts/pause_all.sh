#!/usr/bin/env bash
# Pause the trainings (SIGSTOP), run the idle speed figures and the two test suites, continue.
pids=$(pgrep -f "oversight_rl.train --multirun|popen_loky_posix")
echo "$pids" > /work/runs/pause.pids
kill -STOP $pids; date +%s > /work/runs/pause.start
sleep 2
/work/runs/idle_speed.sh
date +%s > /work/runs/speed.end
rm -rf /tmp/fresh && git clone -q /work/main /tmp/fresh
( cd /tmp/fresh && /usr/bin/time -f "ci wall %e s" bash .ci/run > /work/runs/fresh_ci.log 2>&1; echo "rc=$?" >> /work/runs/fresh_ci.log ) &
( cd /work/main && ATEN_CPU_CAPABILITY=default /usr/bin/time -f "suite wall %e s" .venv/bin/python -m pytest -q > /work/runs/suite_default.log 2>&1; echo "rc=$?" >> /work/runs/suite_default.log ) &
wait
date +%s > /work/runs/pause.end
kill -CONT $pids
