# @package env.params
# Sensitivity configuration switch_fee_2 (docs/model.md section 3): per-switch fee chi -> 2 chi; nothing else changes.
switch_fee_scale: 2.0
