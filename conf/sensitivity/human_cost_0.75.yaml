# @package env.params
# Sensitivity configuration human_cost_0.75 (docs/model.md section 3): human fixed cost k0 -> 0.75 k0; nothing else changes.
human_cost_scale: 0.75
