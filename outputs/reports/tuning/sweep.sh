#!/usr/bin/env bash
# The development sweeps of outputs/reports/tuning/README.md: every job is the paper
# configuration (experiment=paper: its budget, schedules and noise decay) stopped after
# 2,097,152 transitions (2,048 vector steps), with a development evaluation every 262,144
# transitions on the development paths (eval.dev_seed=1, 1,024 per start). No job reaches the
# final report, so the 4,096 final-evaluation paths are never touched. Every setting a job
# varies is named, so the jobs run the same whatever the defaults (they ran with commit 9878b80,
# whose defaults were tau = 0.005, rate_output_gain = 1, actor_delay_updates = 0).
# Two jobs at a time, one torch thread each:  bash outputs/reports/tuning/sweep.sh /work/runs/tuning
set -euo pipefail
out=${1:?usage: sweep.sh OUT_DIR}
common="experiment=paper stop_after_transitions=2097152 eval.dev_interval=262144 progress=false threads=1"
jobs=(
  "sac_tau0.005 algo=hawkes_sac algo.tau=0.005"
  "ddpg_tau0.005 algo=hawkes_ddpg algo.tau=0.005"
  "sac_tau0.02 algo=hawkes_sac algo.tau=0.02"
  "ddpg_tau0.02 algo=hawkes_ddpg algo.tau=0.02"
  "sac_tau0.05 algo=hawkes_sac algo.tau=0.05"
  "ddpg_tau0.05 algo=hawkes_ddpg algo.tau=0.05"
  "ddpg_tau0.1 algo=hawkes_ddpg algo.tau=0.1"
  "ct_random_seed0 algo=hawkes_ct_ddpg algo.rate_output_gain=1 algo.actor_delay_updates=0 algo.tau=0.005 seed=0"
  "ct_random_seed2 algo=hawkes_ct_ddpg algo.rate_output_gain=1 algo.actor_delay_updates=0 algo.tau=0.005 seed=2"
  "ct_flat_delay_seed0 algo=hawkes_ct_ddpg algo.rate_output_gain=0 algo.actor_delay_updates=1536 algo.tau=0.005 seed=0"
  "ct_flat_delay_seed2 algo=hawkes_ct_ddpg algo.rate_output_gain=0 algo.actor_delay_updates=1536 algo.tau=0.005 seed=2"
  "ct_flat_delay_tau0.05_seed0 algo=hawkes_ct_ddpg algo.rate_output_gain=0 algo.actor_delay_updates=1536 algo.tau=0.05 seed=0"
  "ct_flat_delay_tau0.05_seed2 algo=hawkes_ct_ddpg algo.rate_output_gain=0 algo.actor_delay_updates=1536 algo.tau=0.05 seed=2"
)
run() {
  name=$1; shift
  python -m oversight_rl.train $common "$@" hydra.run.dir="$out/$name" > "$out/$name.log" 2>&1 \
    && echo "$name done" || echo "$name FAILED (exit $?)"
}
export -f run; export out common
printf '%s\n' "${jobs[@]}" | xargs -P 2 -I{} bash -c 'run {}'
