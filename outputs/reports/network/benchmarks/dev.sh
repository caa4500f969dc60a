#!/usr/bin/env bash
# Development sweep of the index policy: the three solved prices x threshold {0, 0.5} on 256
# development paths per start (eval.seed=1, not the evaluation seed 2024).
# Run from the repository root: bash outputs/reports/network/benchmarks/dev.sh
set -euo pipefail
out=outputs/reports/network/benchmarks/dev
python=${PYTHON:-.venv/bin/python}
for agents in ${AGENTS:-2 4 8}; do
  for coupling in 0 $($python -c "print(0.5 / ($agents - 1))"); do
    config="N${agents}_m1_c$($python -c "print(round($coupling, 4))")"
    for oracle in oracle:outputs/reports/oracle \
        lambda0.8125:outputs/reports/maps/oracles/human_cost_1.25 \
        lambda1.625:outputs/reports/network/oracles/human_cost_1.5; do
      for threshold in 0 0.5; do
        dir=$out/$config/index_${oracle%%:*}_threshold$threshold
        [ -f "$dir/summary.json" ] && continue
        start=$(date +%s)
        $python -m oversight_rl.evaluate env=network env.agents=$agents env.supervisors=1 \
          env.coupling=$coupling policy=index policy.oracle=${oracle#*:} \
          policy.threshold=$threshold eval.paths=256 eval.seed=1 eval.progress=false \
          threads=1 hydra.run.dir=$dir > /dev/null 2>&1 || { echo "FAILED $dir"; continue; }
        echo "$dir $(( $(date +%s) - start )) s"
      done
    done
  done
done
