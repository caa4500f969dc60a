"""Collocation distributions and the time curriculum of the DGM solvers (docs/model.md section 6).

Per sample (``n`` = update index, ``N`` = number of updates, ``T`` = horizon):

* time: ``t ~ U[T - H_n, T]`` with a fraction ``left_end_fraction`` (12%) exactly at
  ``T - H_n``; ``H_n = min(T, h0 + (T - h0) n / (c N))`` with ``h0 = 0.5`` and
  ``c = curriculum_fraction = 0.35`` (the spec's ``0.5 + 7.5 n / 2100`` at ``N = 6000``);
* filters: a synthetic history on ``[0, t]`` per channel, rate ``U[0.15, 1.25]``, a Poisson
  count of mean ``rate t`` capped at 32, ages ``U[0, t]``; in a fraction 15% of the histories
  every age is mapped ``r -> r^2 / max(t, 0.01)`` (incidents crowd near the present: bursts);
  a fraction 15% of the histories is empty (all filters zero).
  ``z^{k,j} = sum_n exp(-beta_k r^j_n)`` on the active filters;
* project: ``drift (1 - e^{-delta t}) + spread sqrt(max(t, 0.02)) xi`` (oracle: 0.6, 0.7;
  Pure Human: 2.5, 0.6), a fraction 20% replaced by ``U[-5, 6]``;
* error (oracle): ``-m_A sum_n e^{-theta0 r^A_n} + 0.07 xi`` over the history's action
  incidents (``m_A`` the mean action mark, 0.6 at baseline, ``theta0 = 2``), a fraction 15%
  replaced by ``U[-2, 1.3]``.

Where the spec is silent we chose: the squared-age map and the zero filters act on whole
histories (an empty history also has no error contribution); ``xi`` are independent standard
normals. All draws come from a ``torch.Generator``, so a seed fixes every batch.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from oversight_rl.dgm.hjb import StatePoints
from oversight_rl.physics.params import ModelParams


@dataclass
class CollocationConfig:
    """The numbers of the collocation distributions (defaults: the oracle's, docs/model.md
    section 6)."""

    rate_low: float = 0.15
    rate_high: float = 1.25
    max_incidents: int = 32
    squared_age_fraction: float = 0.15
    zero_filter_fraction: float = 0.15
    project_drift: float = 0.6  # Pure Human: 2.5
    project_spread: float = 0.7  # Pure Human: 0.6
    min_time: float = 0.02
    project_wide_fraction: float = 0.2
    project_wide_low: float = -5.0
    project_wide_high: float = 6.0
    error_noise: float = 0.07
    error_wide_fraction: float = 0.15
    error_wide_low: float = -2.0
    error_wide_high: float = 1.3
    left_end_fraction: float = 0.12
    curriculum_start: float = 0.5
    curriculum_fraction: float = 0.35

    def __post_init__(self) -> None:
        for name in ("squared_age_fraction", "zero_filter_fraction", "project_wide_fraction",
                     "error_wide_fraction", "left_end_fraction"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"collocation.{name}={value} is out of range; allowed: [0, 1]")
        if not 0 < self.rate_low <= self.rate_high:
            raise ValueError(f"collocation rates need 0 < rate_low <= rate_high, got "
                             f"[{self.rate_low}, {self.rate_high}]")
        if self.max_incidents < 1:
            raise ValueError(f"collocation.max_incidents={self.max_incidents}; allowed: >= 1")
        if not 0 < self.curriculum_fraction:
            raise ValueError(f"collocation.curriculum_fraction={self.curriculum_fraction}; "
                             "allowed: (0, inf)")


class CollocationSampler:
    """Draws collocation batches of :class:`~oversight_rl.dgm.hjb.StatePoints`.

    Args:
        params: model parameters (horizon, delta, marks, theta0).
        rates: the active filter rates ``beta_k`` ``[K]``.
        config: the distribution's numbers.
        with_error: also draw the recommendation error ``zeta`` (oracle).
        dtype: of the samples.

    Examples:
        >>> sampler = CollocationSampler(ModelParams(), torch.tensor([0.25, 1.0]))
        >>> g = torch.Generator().manual_seed(0)
        >>> points = sampler.sample(4, horizon=8.0, generator=g)
        >>> points.z.shape, points.zeta.shape
        (torch.Size([4, 2, 2]), torch.Size([4]))
    """

    def __init__(
        self,
        params: ModelParams,
        rates: torch.Tensor,
        config: CollocationConfig | None = None,
        with_error: bool = True,
        dtype: torch.dtype = torch.float32,
    ) -> None:
        self.params, self.config = params, config or CollocationConfig()
        self.rates = torch.as_tensor(rates, dtype=dtype)
        self.with_error, self.dtype = with_error, dtype

    def horizon(self, update: int, updates: int) -> float:
        """The curriculum's time window ``H_n``."""
        c, T = self.config, self.params.horizon
        return min(T, c.curriculum_start + (T - c.curriculum_start) * update
                   / (c.curriculum_fraction * updates))

    def sample(self, batch: int, horizon: float | None = None,
               generator: torch.Generator | None = None) -> StatePoints:
        """``batch`` points with ``t ~ U[T - horizon, T]`` (full horizon if None)."""
        c, p = self.config, self.params
        T = p.horizon
        horizon = T if horizon is None else float(horizon)
        if not 0 < horizon <= T:
            raise ValueError(f"horizon={horizon} is out of range; allowed: (0, {T}]")
        kw = {"generator": generator, "dtype": self.dtype}

        def uniform(*shape):
            return torch.rand(*shape, **kw)

        t = T - horizon * uniform(batch)
        t = torch.where(uniform(batch) < c.left_end_fraction, torch.full_like(t, T - horizon), t)

        # synthetic incident histories on [0, t], per channel
        rate = c.rate_low + (c.rate_high - c.rate_low) * uniform(batch, 2)
        counts = torch.poisson(rate * t[:, None], generator=generator).clamp_(max=c.max_incidents)
        counts = torch.where(uniform(batch, 1) < c.zero_filter_fraction, 0.0, counts)
        slots = torch.arange(c.max_incidents, dtype=self.dtype)
        present = slots < counts[..., None]  # [B, 2, S]
        ages = uniform(batch, 2, c.max_incidents) * t[:, None, None]
        squared = (ages * ages / t.clamp(min=0.01)[:, None, None])
        ages = torch.where((uniform(batch) < c.squared_age_fraction)[:, None, None], squared, ages)
        decay = torch.exp(-ages[..., None] * self.rates)  # [B, 2, S, K]
        z = (decay * present[..., None]).sum(2)

        xi = torch.randn(batch, **kw)
        x = (c.project_drift * (1.0 - torch.exp(-p.delta * t))
             + c.project_spread * t.clamp(min=c.min_time).sqrt() * xi)
        wide = c.project_wide_low + (c.project_wide_high - c.project_wide_low) * uniform(batch)
        x = torch.where(uniform(batch) < c.project_wide_fraction, wide, x)

        zeta = None
        if self.with_error:
            mean_mark = 0.5 * (p.action_mark_low + p.action_mark_high)
            recent = (torch.exp(-p.error_reversion * ages[:, 1]) * present[:, 1]).sum(1)
            zeta = -mean_mark * recent + c.error_noise * torch.randn(batch, **kw)
            wide = c.error_wide_low + (c.error_wide_high - c.error_wide_low) * uniform(batch)
            zeta = torch.where(uniform(batch) < c.error_wide_fraction, wide, zeta)
        return StatePoints(t, x, z, zeta)

