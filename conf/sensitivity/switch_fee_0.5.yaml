# @package env.params
# Sensitivity configuration switch_fee_0.5 (docs/model.md section 3): per-switch fee chi -> 0.5 chi; nothing else changes.
switch_fee_scale: 0.5
