"""Analysis: Monte Carlo evaluation on common-noise paths, the summary statistics of the
reported measurements, tables and figures, and the fixed-policy baselines."""

from oversight_rl.analysis.baselines import ConstantPolicy, PureAIPolicy
from oversight_rl.analysis.evaluator import EvalConfig, Evaluator, paired_contrast

__all__ = ["ConstantPolicy", "EvalConfig", "Evaluator", "PureAIPolicy", "paired_contrast"]
