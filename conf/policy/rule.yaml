# The simple rule (docs/model.md section 6.6): take back at take_back_at incidents in the last
# window time units, supervise at (action, effort), hand back after hand_back_after quiet units
_target_: oversight_rl.evaluation.rule.RulePolicy
take_back_at: 2
window: 1.0
hand_back_after: 1.0
action: 0.75
effort: 1.0
switch_rate: 4.0
