"""Goodness of fit by the time-rescaling theorem (docs/calibration.md).

Under the model, each stream's type-``i`` incidents at the times ``Lambda^i(t_n)`` of their
compensator form a unit-rate Poisson process on ``[0, Lambda^i(T)]``. The independent streams
laid end to end form one on ``[0, sum_s Lambda_s^i(T)]``, whose gaps are independent unit
exponentials, so ``u = 1 - exp(-gap)`` is uniform (the last, censored gap left out; laying
the streams end to end keeps the many short streams' gaps unbiased, where gaps within each
stream alone would be cut short by its horizon). Per type, the Kolmogorov-Smirnov test of the
``u``. With estimated parameters the test is somewhat conservative.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from scipy import stats

from oversight_rl.calibration.likelihood import LogLikelihood

TYPE_NAMES = ("state", "action")


def time_rescaling(ll: LogLikelihood, theta: torch.Tensor
                   ) -> tuple[dict[str, dict], dict[str, np.ndarray]]:
    """Per type, the KS statistic, p-value and number of gaps, and the ``u`` themselves."""
    hist = ll.hist
    with torch.no_grad():
        at_incidents = ll.compensators_at_incidents(theta).numpy()
        at_ends = ll.compensators_at_ends(theta).numpy()
    tests, uniforms = {}, {}
    for i, name in enumerate(TYPE_NAMES):
        offsets = np.concatenate([[0.0], np.cumsum(at_ends[:-1, i])])  # each stream's start
        mine = hist.types == i
        rescaled = offsets[hist.stream[mine]] + at_incidents[mine, i]  # sorted: stream, time
        u = -np.expm1(-np.diff(rescaled, prepend=0.0))
        uniforms[name] = u
        if len(u):
            ks = stats.kstest(u, "uniform")
            tests[name] = {"ks": float(ks.statistic), "p_value": float(ks.pvalue), "gaps": len(u)}
        else:
            tests[name] = {"ks": math.nan, "p_value": math.nan, "gaps": 0}
    return tests, uniforms
