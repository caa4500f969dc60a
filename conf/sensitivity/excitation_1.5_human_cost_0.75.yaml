# @package env.params
# Sensitivity configuration excitation_1.5_human_cost_0.75 (docs/model.md section 3): crossing: A = 1.5 A0 and k0 -> 0.75 k0; nothing else changes.
excitation_scale: 1.5
human_cost_scale: 0.75
