# @package env.params
# Sensitivity configuration excitation_0.5 (docs/model.md section 3): excitation matrix A = 0.5 A0; nothing else changes.
excitation_scale: 0.5
