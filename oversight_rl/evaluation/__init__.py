"""Evaluation: Monte Carlo evaluation of any policy on common-noise paths, the summary statistics
of the reported measurements, the fixed-policy baselines and a run's ``summary.json``."""

from oversight_rl.evaluation.baselines import ConstantPolicy, PureAIPolicy
from oversight_rl.evaluation.evaluator import EvalConfig, Evaluator, paired_contrast

__all__ = ["ConstantPolicy", "EvalConfig", "Evaluator", "PureAIPolicy", "paired_contrast"]
