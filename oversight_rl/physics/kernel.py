"""The power-law Hawkes kernel and its exponential-mixture fit (docs/model.md section 2).

``phi(r) = (1 + rho r)^(-beta)`` is represented in the simulator by
``sum_k w_k exp(-beta_k r)`` on the public filter grid ``beta_k = k / 4``, with ``w_k >= 0``
fitted by non-negative least squares on the grid ``r = 0, h, ..., T`` with
``h = ModelParams.kernel_fit_step`` (the decision interval 0.05 by default: 161 points, 5 non-zero
weights at baseline).

Run ``python -m oversight_rl.physics.kernel`` to print the fit of the baseline parameters.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from scipy.optimize import nnls

from oversight_rl.physics.params import ModelParams


def power_law_kernel(r, rho: float, beta: float):
    """``phi(r) = (1 + rho r)^(-beta)``."""
    return (1.0 + rho * r) ** (-beta)


@dataclass(frozen=True)
class KernelFit:
    """Non-negative least-squares fit of the power-law kernel by an exponential mixture.

    Attributes:
        grid_points: number of points of the fit grid.
        rates: the filter grid ``beta_k``.
        weights: the fitted ``w_k >= 0`` (zeros kept so the filter grid stays the public one).
        residual_rms: root-mean-square error of the fit on the fit grid.
        max_abs_error: largest absolute error on the fit grid.
    """

    rates: np.ndarray
    weights: np.ndarray
    residual_rms: float
    max_abs_error: float
    grid_points: int

    @property
    def n_nonzero(self) -> int:
        return int(np.count_nonzero(self.weights))

    @property
    def active(self) -> np.ndarray:
        """Indices of the filters with non-zero weight."""
        return np.flatnonzero(self.weights)

    def __call__(self, r):
        """The fitted mixture ``sum_k w_k exp(-beta_k r)`` at ``r`` (array-like)."""
        r = np.asarray(r, dtype=float)
        return np.exp(-np.multiply.outer(r, self.rates)) @ self.weights

    def describe(self) -> str:
        header = (
            f"exponential-mixture fit: {self.n_nonzero} of {len(self.rates)} weights non-zero, "
            f"residual RMS {self.residual_rms:.3e}, max |error| {self.max_abs_error:.3e} "
            f"on {self.grid_points} grid points"
        )
        lines = [header, "   k   beta_k      w_k"]
        for k, (rate, w) in enumerate(zip(self.rates, self.weights), start=1):
            lines.append(f"  {k:2d}  {rate:6.3f}  {w:.6e}")
        return "\n".join(lines)


def fit_kernel(params: ModelParams) -> KernelFit:
    """Fit the mixture weights for ``params`` (cached on the parameters that matter)."""
    return fit_shape(params, params.kernel_rho, params.kernel_beta)


def fit_shape(params: ModelParams, rho: float, beta: float) -> KernelFit:
    """The fit of the power law of shape ``(rho, beta)`` on the fit grid and filter rates of
    ``params`` (what :func:`fit_kernel` does for ``params``' own shape; the calibration asks it
    for the shapes its optimiser tries)."""
    points = round(params.horizon / params.kernel_fit_step) + 1
    return _fit(
        float(rho), float(beta), params.horizon, points, tuple(params.filter_rates.tolist())
    )


def fit_design(params: ModelParams) -> tuple[np.ndarray, np.ndarray]:
    """The fit grid ``r = 0, h, ..., T`` and the design matrix ``exp(-beta_k r)`` of the
    least-squares fit of ``params`` (``[points]`` and ``[points, K]``)."""
    points = round(params.horizon / params.kernel_fit_step) + 1
    return _design(params.horizon, points, params.filter_rates)


def _design(horizon: float, points: int, rates: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    r = np.linspace(0.0, horizon, points)
    return r, np.exp(-np.multiply.outer(r, rates))


@functools.lru_cache(maxsize=64)
def _fit(
    rho: float, beta: float, horizon: float, points: int, rates: tuple[float, ...]
) -> KernelFit:
    rates_arr = np.asarray(rates)
    r, design = _design(horizon, points, rates_arr)
    target = power_law_kernel(r, rho, beta)
    weights, _ = nnls(design, target, maxiter=50 * len(rates_arr))
    error = design @ weights - target
    return KernelFit(
        rates=rates_arr,
        weights=weights,
        residual_rms=float(np.sqrt(np.mean(error**2))),
        max_abs_error=float(np.max(np.abs(error))),
        grid_points=points,
    )


def main() -> None:
    print(fit_kernel(ModelParams()).describe())


if __name__ == "__main__":
    main()
