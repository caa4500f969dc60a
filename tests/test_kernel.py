"""The power-law kernel's exponential-mixture fit on the public filter grid."""

from __future__ import annotations

import subprocess
import sys

import numpy as np

from oversight_rl.physics.kernel import fit_kernel, power_law_kernel
from oversight_rl.physics.params import ModelParams


def test_fit_is_non_negative_sparse_and_accurate():
    p = ModelParams()
    fit = fit_kernel(p)
    np.testing.assert_allclose(fit.rates, np.arange(1, 21) / 4)
    assert (fit.weights >= 0).all() and 1 <= fit.n_nonzero < 20
    r = np.linspace(0, p.horizon, 997)
    error = np.abs(fit(r) - power_law_kernel(r, p.kernel_rho, p.kernel_beta))
    assert error.max() <= fit.max_abs_error + 1e-12 and fit.max_abs_error < 0.01
    assert fit.residual_rms < 1e-3
    np.testing.assert_array_equal(fit.active, np.flatnonzero(fit.weights))


def test_default_fit_on_the_decision_grid_has_the_five_weights_of_the_spec():
    """161 points r = 0, 0.05, ..., 8: exactly 5 non-zero weights, at rates 0.25, 1, 1.25, 2, 5."""
    fit = fit_kernel(ModelParams())
    assert fit.grid_points == 161
    np.testing.assert_allclose(fit.rates[fit.active], [0.25, 1.0, 1.25, 2.0, 5.0])
    fine = fit_kernel(ModelParams(kernel_fit_step=0.002))  # a finer grid: 6 weights, same mass
    assert fine.grid_points == 4001 and fine.n_nonzero == 6
    np.testing.assert_allclose((fine.weights / fine.rates).sum(),
                               (fit.weights / fit.rates).sum(), rtol=1e-3)


def test_fit_follows_the_kernel_parameters():
    slow = fit_kernel(ModelParams(kernel_beta=1.2, allow_explosive=True))
    fast = fit_kernel(ModelParams(kernel_beta=3.0))
    # a heavier tail puts more weight on the slow filters
    assert slow.weights[:4].sum() > fast.weights[:4].sum()


def test_command_prints_the_fit():
    out = subprocess.run([sys.executable, "-m", "oversight_rl.physics.kernel"], capture_output=True,
                         text=True, check=True, timeout=120).stdout
    assert "weights non-zero" in out and "residual RMS" in out and len(out.splitlines()) == 22
