#!/bin/bash
# evaluate the committed Hawkes-PPO policy under several CPU-capability settings
cd /work/main
for setting in "native" "ATEN_CPU_CAPABILITY=avx2" "ATEN_CPU_CAPABILITY=avx2 MKL_ENABLE_INSTRUCTIONS=AVX2" "ATEN_CPU_CAPABILITY=default"; do
  envs=""; [ "$setting" != native ] && envs="$setting"
  out=/work/runs/s7/xcpu/$(echo "$setting" | tr ' =' '__')
  env $envs .venv/bin/python -m oversight_rl.evaluate checkpoint=outputs/reports/hawkes_ppo/best.pt hydra.run.dir=$out eval.progress=false > $out.log 2>&1
  echo "$setting: $(python3 -c "import json; d=json.load(open('$out/summary.json')); print(repr(d['ai_start']['objective']['mean']), repr(d['human_start']['objective']['mean']))")"
done
