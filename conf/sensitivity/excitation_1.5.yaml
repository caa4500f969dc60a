# @package env.params
# Sensitivity configuration excitation_1.5 (docs/model.md section 3): excitation matrix A = 1.5 A0; nothing else changes.
excitation_scale: 1.5
