#!/bin/bash
# The delegation-map reports of this folder, from the repository root (each command writes a
# run folder of its own; they were run one after the other under `nice -n 15`).
set -e
python -m oversight_rl.maps checkpoint=outputs/reports/hawkes_ppo/best.pt \
    oracle=outputs/reports/oracle eval.progress=false hydra.run.dir=outputs/reports/maps/hawkes_ppo
python -m oversight_rl.maps checkpoint=outputs/reports/ppo/best.pt \
    oracle=outputs/reports/oracle eval.progress=false hydra.run.dir=outputs/reports/maps/ppo
python -m oversight_rl.maps policy=dgm policy.run_dir=outputs/reports/oracle \
    eval.progress=false hydra.run.dir=outputs/reports/maps/oracle
# the oracles of the sensitivity configurations, then the thresholds across configurations
for cfg in excitation_1.5:excitation_scale=1.5 human_cost_1.25:human_cost_scale=1.25 \
           excitation_0.5:excitation_scale=0.5 human_cost_0.75:human_cost_scale=0.75; do
    python -m oversight_rl.solve benchmark=oracle env.params.${cfg#*:} solve.progress=false \
        eval.progress=false hydra.run.dir=outputs/reports/maps/oracles/${cfg%%:*}
done
python outputs/reports/maps/sensitivity.py
