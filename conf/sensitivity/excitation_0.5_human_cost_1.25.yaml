# @package env.params
# Sensitivity configuration excitation_0.5_human_cost_1.25 (docs/model.md section 3): crossing: A = 0.5 A0 and k0 -> 1.25 k0; nothing else changes.
excitation_scale: 0.5
human_cost_scale: 1.25
