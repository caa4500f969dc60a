# Constant controls (a, e, nu) at every decision epoch
_target_: oversight_rl.evaluation.baselines.ConstantPolicy
action: 0.5
effort: 0.5
switch_rate: 0.0
