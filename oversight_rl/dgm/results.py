"""Finding solved benchmarks for method-comparison tables and figures.

A solve run folder (``outputs/solve/<benchmark>/<timestamp>/``) holds ``summary.json`` in the
evaluator's schema and ``benchmark.json``; :func:`latest_benchmark_summaries` returns the newest
of each benchmark under a root, keyed by the table label ("Oracle", "Pure Human").
"""

from __future__ import annotations

import json
from pathlib import Path

from oversight_rl.dgm.config import BENCHMARKS

LABELS = {"pure_human": "Pure Human", "oracle": "Oracle"}


def latest_benchmark_runs(root: str | Path = "outputs/solve") -> dict[str, Path]:
    """``{label: run folder}`` of the newest complete run of each benchmark under ``root``
    (folder names are timestamps, so the lexicographic maximum is the newest)."""
    root = Path(root)
    out = {}
    for name in BENCHMARKS:
        runs = sorted(p.parent for p in (root / name).glob("*/benchmark.json")
                      if (p.parent / "summary.json").is_file())
        if runs:
            out[LABELS[name]] = runs[-1]
    return out


def latest_benchmark_summaries(root: str | Path = "outputs/solve") -> dict[str, dict]:
    """``{label: {start: summary}}`` (the evaluator's schema) of the newest benchmark runs.

    Examples:
        >>> latest_benchmark_summaries("/nonexistent")
        {}
    """
    return {label: json.loads((run / "summary.json").read_text())
            for label, run in latest_benchmark_runs(root).items()}
