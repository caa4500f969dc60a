"""Leaf helpers every layer may use: range checks, boolean masks, the learning-rate schedule,
sealed checkpoint files and plain result files."""
