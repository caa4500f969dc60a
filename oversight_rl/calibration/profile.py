"""Profile-likelihood intervals (docs/calibration.md): the values ``psi`` of one parameter
where ``2 (log L(theta_hat) - max_{theta: theta_i = psi} log L(theta))`` reaches the
chi-square(1) quantile of the level. Unlike the Wald interval they follow a curved or skewed
likelihood (the kernel shape's ``rho`` and ``beta`` lie on a curved ridge), at the price of one
constrained fit per trial value."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from scipy import optimize, stats

STEPS = 40  # trial steps outward, doubling, before the interval is called open


def profile_interval(
    maximise: Callable[[np.ndarray, list], tuple[float, np.ndarray]],
    theta: np.ndarray,
    top: float,
    index: int,
    bounds: list[tuple[float | None, float | None]],
    step: float,
    level: float,
) -> tuple[float, float]:
    """The profile-likelihood interval of parameter ``index``.

    Args:
        maximise: ``(start, bounds) -> (max log L, argmax)`` under those bounds.
        theta: the estimate; ``top`` its log-likelihood.
        index: the parameter.
        bounds: the parameter space.
        step: the first trial step (its standard error, say).
        level: the confidence level.

    Returns:
        ``(low, high)``; an end is the bound of the parameter space when the deficit stays
        below the quantile up to it, and infinite when it does so for :data:`STEPS` doublings.
    """
    quantile = float(stats.chi2.ppf(level, 1))
    warm = {"x": theta.copy()}

    def excess(value: float) -> float:
        fixed = list(bounds)
        fixed[index] = (value, value)
        start = warm["x"].copy()
        start[index] = value
        best, x = maximise(start, fixed)
        warm["x"] = x
        return 2.0 * (top - best) - quantile

    ends = []
    for direction in (-1.0, 1.0):
        edge = bounds[index][0 if direction < 0 else 1]
        inner, size, end = float(theta[index]), step, math.inf * direction
        warm["x"] = theta.copy()
        for _ in range(STEPS):
            trial = inner + direction * size
            if edge is not None and (trial - edge) * direction >= 0:
                trial = edge
            if excess(trial) > 0:
                end = optimize.brentq(excess, inner, trial, xtol=1e-4 * step)
                break
            if trial == edge:
                end = edge
                break
            inner, size = trial, 2.0 * size
        ends.append(end)
    return ends[0], ends[1]
