#!/usr/bin/env bash
# The network benchmarks of this folder's README: every policy on the same 4,096 common-noise
# paths per start (eval.seed 2024; every path's objective in paths.csv, not committed), N in {2, 4, 8}, m = 1, c in {0, 0.5 / (N - 1)}.
# Run from the repository root: bash outputs/reports/network/benchmarks/run.sh
set -euo pipefail
set -f  # the oracle lists ([a,b]) are words, not patterns
out=outputs/reports/network/benchmarks/runs
paths=${PATHS:-4096}
python=${PYTHON:-.venv/bin/python}
for agents in ${AGENTS:-2 4 8}; do
  for coupling in 0 $($python -c "print(0.5 / ($agents - 1))"); do
    config="N${agents}_m1_c$($python -c "print(round($coupling, 4))")"
    for policy in pure_ai static "static policy.oracle=outputs/reports/oracle" \
        "index policy.oracle=outputs/reports/oracle" \
        "index policy.oracle=outputs/reports/maps/oracles/human_cost_1.25" \
        "index policy.oracle=outputs/reports/network/oracles/human_cost_1.5"; do
      name=$(echo "$policy" | sed -e 's/ policy.oracle=outputs\/reports\/oracle/_oracle/' \
        -e 's/ policy.oracle=outputs\/reports\/maps\/oracles\/human_cost_1.25/_lambda0.8125/' \
        -e 's/ policy.oracle=outputs\/reports\/network\/oracles\/human_cost_1.5/_lambda1.625/')
      dir=$out/$config/$name
      [ -f "$dir/summary.json" ] && continue
      start=$(date +%s)
      $python -m oversight_rl.evaluate env=network env.agents=$agents env.supervisors=1 \
        env.coupling=$coupling policy=$policy eval.paths=$paths eval.save_paths=true \
        eval.progress=false threads=1 hydra.run.dir=$dir > /dev/null 2>&1 || {
          echo "FAILED $config $name"; continue; }
      echo "$config $name $(( $(date +%s) - start )) s"
    done
  done
done
# the heterogeneous network of NETWORK.md section 8: N = 4, m = 1, agent 3 at excitation 1.5
# (c = 0); the index takes each agent's own oracle (agent 3: the excitation-1.5 solve)
config=N4_m1_c0_het
base=outputs/reports/oracle
risky=outputs/reports/maps/oracles/excitation_1.5
for policy in pure_ai static "index policy.oracle=[$base,$base,$base,$risky]"; do
  name=$(echo "$policy" | sed -e 's/ policy.oracle=.*/_own_oracles/')
  dir=$out/$config/$name
  [ -f "$dir/summary.json" ] && continue
  start=$(date +%s)
  $python -m oversight_rl.evaluate env=network env.agents=4 env.supervisors=1 env.coupling=0 \
    'env.agent_scales.excitation_scale=[1,1,1,1.5]' policy=$policy eval.paths=$paths \
    eval.save_paths=true eval.progress=false threads=1 hydra.run.dir=$dir > /dev/null 2>&1 || {
      echo "FAILED $config $name"; continue; }
  echo "$config $name $(( $(date +%s) - start )) s"
done
