"""The exact log-likelihood of an incident log under the model's intensity, in float64 with
autograd (docs/calibration.md):

    log L = sum_n log lambda^{i_n}(t_n) - sum_i int_0^T lambda^i dt
    lambda^i(t) = mu_i + (1 - e_bar(t)) sum_j A_ij sum_k w_k Z^{k,j}(t)

The kernel's weights ``w`` are the simulator's: the non-negative least-squares fit of the power
law ``(1 + rho r)^(-beta)`` on the fixed filter rates
(:func:`~oversight_rl.physics.kernel.fit_shape`). On the fit's active set the weights are the
plain least-squares solution ``w_active = pinv(D_active) phi(r; rho, beta)``, a smooth function
of ``(rho, beta)``; that is the expression autograd differentiates (the active set itself is
fixed locally, so the likelihood is continuous and smooth between the shapes where a weight
enters or leaves it).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import numpy as np
import torch

from oversight_rl.calibration.history import Histories, histories
from oversight_rl.calibration.log import IncidentLog
from oversight_rl.physics.kernel import fit_design, fit_kernel, fit_shape
from oversight_rl.physics.params import ModelParams

# the estimated parameters, by their ModelParams fields, in the order of the parameter vector
# (:func:`to_vector` / :func:`from_vector` / :func:`unpack` are the only code that knows it)
PARAMETERS = ("baseline_state", "baseline_action", "excitation_ss", "excitation_sa",
              "excitation_as", "excitation_aa", "kernel_rho", "kernel_beta")
SYMBOLS = ("mu_S", "mu_A", "A_SS", "A_SA", "A_AS", "A_AA", "rho", "beta")
BASELINE = ("baseline_state", "baseline_action")  # mu [2]
EXCITATION = (("excitation_ss", "excitation_sa"), ("excitation_as", "excitation_aa"))  # A [2, 2]
_MU = [PARAMETERS.index(name) for name in BASELINE]
_A = [PARAMETERS.index(name) for row in EXCITATION for name in row]
_RHO, _BETA = PARAMETERS.index("kernel_rho"), PARAMETERS.index("kernel_beta")


def to_vector(values: ModelParams | Mapping[str, float]) -> np.ndarray:
    """The parameter vector (order of :data:`PARAMETERS`) of a model, whose excitation is its
    ``excitation_matrix`` (``excitation_scale`` applied), or of values by field name."""
    if isinstance(values, ModelParams):
        a = values.excitation_matrix
        values = {"baseline_state": values.baseline_state,
                  "baseline_action": values.baseline_action,
                  **{name: a[i, j] for i, row in enumerate(EXCITATION)
                     for j, name in enumerate(row)},
                  "kernel_rho": values.kernel_rho, "kernel_beta": values.kernel_beta}
    missing = [name for name in PARAMETERS if name not in values]
    if missing:
        raise ValueError(f"to_vector: values lack {', '.join(missing)}; allowed: a ModelParams "
                         f"or a mapping with every one of {', '.join(PARAMETERS)}")
    return np.array([float(values[name]) for name in PARAMETERS])


def from_vector(theta: np.ndarray | torch.Tensor) -> dict[str, float]:
    """The ``ModelParams`` fields of a parameter vector (with ``excitation_scale=1`` they are the
    model: see :func:`model_of`)."""
    if len(theta) != len(PARAMETERS):
        raise ValueError(f"from_vector: a vector of {len(theta)} values; allowed: "
                         f"{len(PARAMETERS)} ({', '.join(PARAMETERS)})")
    return {name: float(v) for name, v in zip(PARAMETERS, theta)}


def model_of(base: ModelParams, theta: np.ndarray, **changes) -> ModelParams:
    """``base`` with the parameter vector's values (and ``excitation_scale=1``: the vector's
    excitation is the matrix itself) and ``changes``."""
    return dataclasses.replace(base, **from_vector(theta), excitation_scale=1.0, **changes)


def branching_ratios(params: ModelParams) -> dict[str, float]:
    """The two branching ratios of a model, as :class:`~.fit.Calibration` reports its estimate's:
    ``power_law`` (``ModelParams.branching_ratio``) and ``mixture``, the spectral radius of ``A``
    times the fitted mixture's integral ``sum_k w_k / beta_k`` (what the simulator runs)."""
    fit = fit_kernel(params)
    return {"power_law": params.branching_ratio,
            "mixture": params.excitation_radius * float(np.sum(fit.weights / fit.rates))}


class MixtureKernel:
    """The simulator's mixture weights as a differentiable function of ``(rho, beta)``, on the
    fit grid and filter rates of ``params``."""

    def __init__(self, params: ModelParams) -> None:
        self.params = params
        r, design = fit_design(params)
        self.rates = params.filter_rates
        self._r = torch.as_tensor(r, dtype=torch.float64)
        self._design = design
        self._pinv: dict[tuple[int, ...], torch.Tensor] = {}

    def active(self, rho: float, beta: float) -> np.ndarray:
        """The active set of the simulator's fit at ``(rho, beta)``."""
        return fit_shape(self.params, rho, beta).active

    def weights(self, rho: torch.Tensor, beta: torch.Tensor) -> torch.Tensor:
        """``w [K]`` (float64, differentiable in ``rho`` and ``beta``)."""
        active = tuple(self.active(rho.item(), beta.item()).tolist())
        if active not in self._pinv:
            self._pinv[active] = torch.linalg.pinv(
                torch.as_tensor(self._design[:, list(active)], dtype=torch.float64))
        target = (1.0 + rho * self._r) ** (-beta)
        w = torch.zeros(len(self.rates), dtype=torch.float64)
        return w.index_put((torch.tensor(active, dtype=torch.long),), self._pinv[active] @ target)

    def integral(self, w: torch.Tensor) -> torch.Tensor:
        """``int_0^inf sum_k w_k exp(-beta_k r) dr = sum_k w_k / beta_k``."""
        return (w / torch.as_tensor(self.rates, dtype=torch.float64)).sum()


def unpack(theta: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(mu [2], A [2, 2], rho, beta)`` of a parameter vector (a tensor, differentiable, or an
    array)."""
    return theta[_MU], theta[_A].reshape(2, 2), theta[_RHO], theta[_BETA]


class LogLikelihood:
    """``log L(theta)`` of a log's :class:`~oversight_rl.calibration.history.Histories`.

    Args:
        hist: the log's numbers.
        kernel: the mixture weights of the model's fit grid.
    """

    def __init__(self, hist: Histories, kernel: MixtureKernel) -> None:
        self.hist, self.kernel = hist, kernel

        def t(a):
            return torch.as_tensor(a, dtype=torch.float64)

        self.types = torch.as_tensor(hist.types, dtype=torch.long)
        self.keep, self.z, self.times = t(hist.keep), t(hist.z), t(hist.times)
        self.drive, self.horizons = t(hist.drive), t(hist.horizons)
        self.stream_drive_end = t(hist.drive_end)
        self.drive_end = self.stream_drive_end.sum(0)  # [2, K] over all streams
        self.observed_time = float(hist.horizons.sum())

    @classmethod
    def of(cls, log: IncidentLog, params: ModelParams, microstep: float | None = None
           ) -> LogLikelihood:
        """The likelihood of ``log`` (in model time units) on ``params``' filter rates, fit grid
        and AI effort; with ``microstep``, that of the simulator's discretisation."""
        return cls(histories(log, params.filter_rates, params.ai_effort, microstep),
                   MixtureKernel(params))

    def intensities(self, theta: torch.Tensor) -> torch.Tensor:
        """``lambda^{i_n}(t_n)`` at each incident ``[n]``."""
        mu, a, rho, beta = unpack(theta)
        excitation = self.z @ self.kernel.weights(rho, beta)  # H^j at each incident, [n, 2]
        return mu[self.types] + self.keep * (a[self.types] * excitation).sum(-1)

    def compensator(self, theta: torch.Tensor) -> torch.Tensor:
        """``sum_i int_0^T lambda^i dt`` summed over the streams."""
        mu, a, rho, beta = unpack(theta)
        excited = self.drive_end @ self.kernel.weights(rho, beta)  # [2]: per exciting type
        return mu.sum() * self.observed_time + (a * excited[None, :]).sum()

    def __call__(self, theta: torch.Tensor) -> torch.Tensor:
        return self.intensities(theta).log().sum() - self.compensator(theta)

    def compensators_at_incidents(self, theta: torch.Tensor) -> torch.Tensor:
        """``Lambda^i(t_n) = int_0^{t_n} lambda^i dt`` of both types at each incident
        ``[n, 2]`` (from its stream's start; the time-rescaling check)."""
        mu, a, rho, beta = unpack(theta)
        excited = self.drive @ self.kernel.weights(rho, beta)  # [n, 2]
        return mu[None, :] * self.times[:, None] + excited @ a.T

    def compensators_at_ends(self, theta: torch.Tensor) -> torch.Tensor:
        """``Lambda^i(T)`` of both types for each stream ``[S, 2]``."""
        mu, a, rho, beta = unpack(theta)
        excited = self.stream_drive_end @ self.kernel.weights(rho, beta)  # [S, 2]
        return mu[None, :] * self.horizons[:, None] + excited @ a.T
