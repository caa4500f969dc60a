# @package env.params
# Sensitivity configuration human_cost_1.25 (docs/model.md section 3): human fixed cost k0 -> 1.25 k0; nothing else changes.
human_cost_scale: 1.25
