#!/usr/bin/env bash
# The development sweep of CT-DDPG's centring (README.md beside this file): Hawkes-CT-DDPG in
# the paper configuration (experiment=paper: budget, schedules, noise decay) stopped after
# 2,097,152 transitions, a development evaluation every 262,144 transitions on the development
# paths (eval.dev_seed=1, 1,024 per start); the 4,096 final-evaluation paths are never touched.
# Two jobs at a time, one torch thread each:
#     bash outputs/reports/gaps/ct_ddpg_centre/sweep.sh /work/runs/ct_centre
#     python outputs/reports/tuning/summarise.py /work/runs/ct_centre outputs/reports/gaps/ct_ddpg_centre
set -euo pipefail
out=${1:?usage: sweep.sh OUT_DIR}
common="experiment=paper stop_after_transitions=2097152 eval.dev_interval=262144 progress=false eval.progress=false threads=1 algo=hawkes_ct_ddpg"
jobs=(
  "ct_policy_seed0 seed=0"
  "ct_policy_seed2 seed=2"
  "ct_behaviour_seed0 seed=0 algo.centre=behaviour algo.label=Hawkes-CT-DDPG-behaviour"
  "ct_behaviour_seed2 seed=2 algo.centre=behaviour algo.label=Hawkes-CT-DDPG-behaviour"
  "ct_batch-mean_seed0 seed=0 algo.centre=batch_mean algo.penalty=1 algo.label=Hawkes-CT-DDPG-batch-mean"
  "ct_batch-mean_seed2 seed=2 algo.centre=batch_mean algo.penalty=1 algo.label=Hawkes-CT-DDPG-batch-mean"
  "ct_batch-mean-10_seed0 seed=0 algo.centre=batch_mean algo.penalty=10 algo.label=Hawkes-CT-DDPG-batch-mean"
  "ct_batch-mean-10_seed2 seed=2 algo.centre=batch_mean algo.penalty=10 algo.label=Hawkes-CT-DDPG-batch-mean"
)
run() {
  name=$1; shift
  python -m oversight_rl.train $common "$@" hydra.run.dir="$out/$name" > "$out/$name.log" 2>&1 \
    && echo "$name done" || echo "$name FAILED (exit $?)"
}
export -f run; export out common
printf '%s\n' "${jobs[@]}" | xargs -P 2 -I{} bash -c 'run {}'
