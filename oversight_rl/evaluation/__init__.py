"""Evaluation: Monte Carlo evaluation of any policy on common-noise paths (one agent or a
network), the summary statistics of the reported measurements, the fixed-policy baselines and a
run's ``summary.json``."""

from oversight_rl.evaluation.baselines import (
    ConstantPolicy,
    PureAIPolicy,
    StaticAssignmentPolicy,
)
from oversight_rl.evaluation.evaluator import (
    EvalConfig,
    Evaluator,
    NetworkEvaluator,
    paired_contrast,
)

__all__ = ["ConstantPolicy", "EvalConfig", "Evaluator", "NetworkEvaluator", "PureAIPolicy",
           "StaticAssignmentPolicy", "paired_contrast"]
