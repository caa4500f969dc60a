# @package env.params
# Sensitivity configuration baseline (docs/model.md section 3): the model parameters of the
# baseline, every multiplier at its default 1 (the ModelParams defaults); sets nothing.
{}
