"""Profile-likelihood intervals (docs/calibration.md): the values ``psi`` of one parameter
where ``2 (log L(theta_hat) - max_{theta: theta_i = psi} log L(theta))`` reaches the
chi-square(1) quantile of the level. Unlike the Wald interval they follow a curved or skewed
likelihood (the kernel shape's ``rho`` and ``beta`` lie on a curved ridge), at the price of one
constrained fit per trial value: each end is bracketed by steps outward from the estimate
(from the Wald end, doubling), then found by regula falsi to a small fraction of the standard
error, every fit starting from the nearest one already made."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy import stats

STEPS = 20  # outward doublings before an end is called open (it is then the bound)
TOLERANCE = 0.02  # of the first step (the standard error): the precision of each end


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
        step: its standard error (or another scale of the first step).
        level: the confidence level.

    Returns:
        ``(low, high)``; an end is the bound of the parameter space (or +-inf without one)
        when the profile stays above the threshold up to it.
    """
    quantile = float(stats.chi2.ppf(level, 1))

    def excess(value: float, start: np.ndarray) -> tuple[float, np.ndarray]:
        fixed = list(bounds)
        fixed[index] = (value, value)
        start = start.copy()
        start[index] = value
        best, x = maximise(start, fixed)
        return 2.0 * (top - best) - quantile, x

    ends = []
    for direction in (-1.0, 1.0):
        edge = bounds[index][0 if direction < 0 else 1]
        inner = (float(theta[index]), -quantile, theta)  # (value, excess, argmax)
        size, outer = np.sqrt(quantile) * step, None
        for _ in range(STEPS):
            trial = inner[0] + direction * size
            if edge is not None and (trial - edge) * direction >= 0:
                trial = edge
            f, x = excess(trial, inner[2])
            if f > 0:
                outer = (trial, f, x)
                break
            inner = (trial, f, x)
            if trial == edge:
                break
            size *= 2.0
        if outer is None:  # open up to the bound (or beyond the steps)
            ends.append(inner[0] if edge is not None else direction * np.inf)
            continue
        while abs(outer[0] - inner[0]) > TOLERANCE * step:
            width = outer[0] - inner[0]
            share = np.clip(-inner[1] / (outer[1] - inner[1]), 0.1, 0.9)  # regula falsi
            trial = inner[0] + share * width
            f, x = excess(trial, inner[2])
            if f > 0:
                outer = (trial, f, x)
            else:
                inner = (trial, f, x)
        ends.append(inner[0] + (outer[0] - inner[0]) * -inner[1] / (outer[1] - inner[1]))
    return ends[0], ends[1]
