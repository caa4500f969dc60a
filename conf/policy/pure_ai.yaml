# Pure AI: I = 1 and nu = 0 forever (AI start only)
_target_: oversight_rl.evaluation.baselines.PureAIPolicy
