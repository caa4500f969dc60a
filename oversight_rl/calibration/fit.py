"""Maximum-likelihood calibration of the incident process from a log (docs/calibration.md):
the estimate (scipy's bounded quasi-Newton L-BFGS-B on the exact float64 likelihood and its
autograd gradient), standard errors from the observed information (the autograd Hessian), Wald
intervals, profile-likelihood intervals for the parameters asked for (the kernel shape by
default), the branching ratio with a delta-method interval, and the time-rescaling check."""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np
import torch
from scipy import optimize, stats

from oversight_rl.calibration.bootstrap import (
    Process,
    p_values,
    simulated_fits,
    studentized_interval,
)
from oversight_rl.calibration.goodness import time_rescaling
from oversight_rl.calibration.history import histories
from oversight_rl.calibration.likelihood import (
    PARAMETERS,
    LogLikelihood,
    MixtureKernel,
    unpack,
)
from oversight_rl.calibration.log import IncidentLog
from oversight_rl.calibration.profile import profile_interval
from oversight_rl.common.checks import SEED_MAX, check_range
from oversight_rl.physics.kernel import fit_shape
from oversight_rl.physics.params import ModelParams

# the optimiser's box: mu > 0 (an incident needs a positive intensity), A >= 0, and a kernel
# shape wide enough for any log the mixture's rates (0.25 to 5) can tell apart; a short log
# can prefer the power law's exponential limit (rho -> 0, beta -> inf, rho beta fixed), which
# the estimate then approaches on beta's upper bound
BOUNDS = ((1e-9, None), (1e-9, None), (0.0, None), (0.0, None), (0.0, None), (0.0, None),
          (1e-3, 1e2), (0.05, 50.0))
# converged when the Newton step from the estimate would gain less than this much
# log-likelihood (the estimate within 0.14 standard errors of the maximum along the worst
# direction; the refit's kinks keep the gradient from vanishing exactly)
NEWTON_GAIN = 0.01


@dataclass
class CalibrationConfig:
    """The ``calibration`` group of ``python -m oversight_rl.calibrate``.

    Attributes:
        level: the confidence level of the intervals.
        profile: the parameters (``ModelParams`` fields) that also get a profile-likelihood
            interval (each costs a few dozen constrained fits).
        microstep: None for the continuous-time likelihood (a real log); the simulator's
            microstep (``env.params.microstep``) for the exact likelihood of the simulator's
            discretisation, whose intensity is frozen on each microstep (logs it simulated).
        max_iterations: the optimiser's iteration limit.
        bootstrap: logs simulated at the estimate for the KS check's bootstrap p-values and
            the bootstrap-t intervals (0: none; each is one more fit, without profiles).
        bootstrap_seed: the seed of those simulations.
    """

    level: float = 0.9
    profile: list[str] = field(default_factory=lambda: ["kernel_rho", "kernel_beta"])
    microstep: float | None = None
    max_iterations: int = 2000
    bootstrap: int = 0
    bootstrap_seed: int = 0

    def __post_init__(self) -> None:
        check_range("calibration.level", self.level, 0.0, 1.0, low_open=True, high_open=True)
        check_range("calibration.max_iterations", self.max_iterations, 1, integer=True)
        if self.microstep is not None:
            check_range("calibration.microstep", self.microstep, 0.0, low_open=True)
        check_range("calibration.bootstrap", self.bootstrap, 0, integer=True)
        check_range("calibration.bootstrap_seed", self.bootstrap_seed, 0, SEED_MAX, integer=True)
        for name in self.profile:
            if name not in PARAMETERS:
                raise ValueError(f"calibration.profile: {name!r} is not an estimated "
                                 f"parameter; allowed: {', '.join(PARAMETERS)}")


@dataclass
class Interval:
    """An estimate with its standard error and Wald interval (NaN where it has none), its
    profile-likelihood interval where one was asked for, and its bootstrap-t interval with
    ``calibration.bootstrap``."""

    value: float
    se: float
    low: float
    high: float
    profile_low: float = math.nan
    profile_high: float = math.nan
    bootstrap_low: float = math.nan
    bootstrap_high: float = math.nan

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclass
class Calibration:
    """The result of :func:`calibrate`.

    Attributes:
        estimates: each parameter (by its ``ModelParams`` field) with its intervals.
        at_bound: the parameters the estimate put on their bound (no Wald interval: the
            observed information does not apply there).
        covariance: the inverse observed information ``[8, 8]`` (NaN rows at a bound).
        branching: the branching ratio as ``ModelParams`` computes it (spectral radius of
            ``A`` times the power law's integral ``1 / (rho (beta - 1))``) and of the fitted
            mixture (times ``sum_k w_k / beta_k``, what the simulator runs).
        goodness: per type (``state``, ``action``) the time-rescaling KS statistic, p-value and
            number of gaps; ``rescaled`` the uniformised gaps.
        params: ``base`` with the fitted parameters (None if they are explosive).
        warnings: what the user must know (an interval reaching 1, a bound, no convergence).
    """

    estimates: dict[str, Interval]
    at_bound: list[str]
    covariance: np.ndarray
    branching: dict[str, Interval]
    goodness: dict[str, dict]
    rescaled: dict[str, np.ndarray]
    log_likelihood: float
    level: float
    incidents: list[int]
    streams: int
    observed_time: float
    fit_seconds: float
    converged: bool
    optimiser: str
    iterations: int
    params: ModelParams | None
    warnings: list[str]

    def vector(self) -> np.ndarray:
        """The estimate in the order of :data:`~oversight_rl.calibration.likelihood.PARAMETERS`."""
        return np.array([self.estimates[p].value for p in PARAMETERS])


def start_point(log: IncidentLog, base: ModelParams) -> np.ndarray:
    """Where the optimiser starts: half the mean rate of each type as its baseline, a weak
    excitation (0.2 on the diagonal, 0.05 off it) and ``base``'s kernel shape."""
    rate = np.maximum(log.counts() / log.observed_time(), 1e-3)
    return np.array([0.5 * rate[0], 0.5 * rate[1], 0.2, 0.05, 0.05, 0.2,
                     base.kernel_rho, base.kernel_beta])


def spectral_radius(a: torch.Tensor) -> torch.Tensor:
    """The larger eigenvalue of a non-negative 2 x 2 matrix (differentiable)."""
    half_gap = 0.5 * (a[0, 0] - a[1, 1])
    return 0.5 * (a[0, 0] + a[1, 1]) + torch.sqrt(half_gap * half_gap + a[0, 1] * a[1, 0])


class Maximiser:
    """L-BFGS-B on ``-log L / n`` with the autograd gradient, under any bounds."""

    def __init__(self, ll: LogLikelihood, max_iterations: int) -> None:
        self.ll, self.max_iterations = ll, max_iterations
        self.scale = max(len(ll.hist.times), 1)

    def objective(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        theta = torch.tensor(x, dtype=torch.float64, requires_grad=True)
        value = -self.ll(theta) / self.scale
        if not torch.isfinite(value):
            return math.inf, np.zeros_like(x)
        (grad,) = torch.autograd.grad(value, theta)
        return value.item(), grad.numpy()

    def run(self, start: np.ndarray, bounds, ftol: float = 1e-14) -> optimize.OptimizeResult:
        return optimize.minimize(self.objective, start, jac=True, method="L-BFGS-B",
                                 bounds=bounds, options={"maxiter": self.max_iterations,
                                                         "ftol": ftol, "gtol": 1e-9})

    def __call__(self, start: np.ndarray, bounds) -> tuple[float, np.ndarray]:
        """``(max log L, argmax)`` under ``bounds`` (the profile's constrained fits, to
        about 1e-7 in log-likelihood per incident: far below the chi-square threshold)."""
        result = self.run(start, bounds, ftol=1e-11)
        return -result.fun * self.scale, result.x


def calibrate(log: IncidentLog, base: ModelParams | None = None,
              config: CalibrationConfig | None = None) -> Calibration:
    """The maximum-likelihood calibration of ``log``.

    Args:
        log: the incident log.
        base: the model whose fit grid, filter rates and AI-regime effort the likelihood uses,
            and whose other parameters the fitted ``params`` keep (the baseline if None).
        config: level, profiled parameters and iteration limit.

    Examples:
        >>> from oversight_rl.calibration.simulate import Schedule, simulate_log
        >>> log, _ = simulate_log(ModelParams(), Schedule(), streams=64, seed=3)
        >>> fit = calibrate(log, config=CalibrationConfig(profile=[]))
        >>> fit.converged, sorted(fit.goodness)
        (True, ['action', 'state'])
    """
    base = base or ModelParams()
    config = config or CalibrationConfig()
    start = time.perf_counter()
    hist = histories(log, base.filter_rates, base.ai_effort, config.microstep)
    ll = LogLikelihood(hist, MixtureKernel(base))
    maximiser = Maximiser(ll, config.max_iterations)
    result = maximiser.run(start_point(log, base), BOUNDS)
    gain = newton_gain(ll, result.x)
    if not gain < NEWTON_GAIN:  # a line search stopped on a kink of the refit: once more
        result = maximiser.run(result.x, BOUNDS)
        gain = newton_gain(ll, result.x)
    theta = torch.tensor(result.x, dtype=torch.float64)
    top = float(ll(theta))
    estimates, covariance, at_bound, warnings = _observed_information(ll, theta, config.level)
    for name in config.profile:
        i = PARAMETERS.index(name)
        step = estimates[name].se if math.isfinite(estimates[name].se) else 0.1 * result.x[i]
        low, high = profile_interval(maximiser, result.x, top, i, list(BOUNDS), step,
                                     config.level)
        estimates[name] = dataclasses.replace(estimates[name], profile_low=low, profile_high=high)
    branching = _branching(ll, theta, covariance, at_bound, config.level)
    warnings += _branching_warnings(branching, config.level)
    converged = gain < NEWTON_GAIN
    if not converged:
        warnings.insert(0, f"the optimiser did not converge ({result.message}; a Newton step "
                        f"would still gain {gain:.3g} in log-likelihood): the estimates are not "
                        "a maximum")
    params = None
    if branching["mixture"].value < 1:  # what the simulator runs is not explosive
        values = dict(zip(PARAMETERS, result.x.tolist()))
        explosive_tail = not branching["power_law"].value < 1
        params = dataclasses.replace(base, **values, excitation_scale=1.0,
                                     allow_explosive=base.allow_explosive or explosive_tail)
    goodness, rescaled = time_rescaling(ll, theta)
    if config.bootstrap:
        _bootstrap(goodness, estimates, branching, log, base, config, result.x)
    return Calibration(
        estimates=estimates, at_bound=at_bound, covariance=covariance, branching=branching,
        goodness=goodness, rescaled=rescaled, log_likelihood=top, level=config.level,
        incidents=[int(c) for c in log.counts()], streams=len(log.streams),
        observed_time=log.observed_time(), fit_seconds=time.perf_counter() - start,
        converged=converged, optimiser=f"{result.message} (Newton gain {gain:.2g})",
        iterations=int(result.nit), params=params, warnings=warnings)


def _bootstrap(goodness: dict[str, dict], estimates: dict[str, Interval],
               branching: dict[str, Interval], log: IncidentLog, base: ModelParams,
               config: CalibrationConfig, x: np.ndarray) -> None:
    """Adds each type's bootstrap p-value to ``goodness`` and the bootstrap-t interval to each
    estimate and branching ratio (see :mod:`.bootstrap`)."""
    values = dict(zip(PARAMETERS, x.tolist()))
    weights = fit_shape(base, values["kernel_rho"], values["kernel_beta"]).weights
    process = Process(mu=x[:2], excitation=x[2:6].reshape(2, 2), weights=weights,
                      rates=base.filter_rates, ai_effort=base.ai_effort)
    refit = dataclasses.replace(config, profile=[], bootstrap=0)
    fits = simulated_fits(process, log, lambda simulated: calibrate(simulated, base, refit),
                          config.bootstrap, config.bootstrap_seed, config.microstep)
    observed = {k: g["ks"] for k, g in goodness.items() if g["gaps"]}
    p = p_values(observed, [{k: f.goodness[k]["ks"] for k in observed} for f in fits])
    for name, value in p.items():
        goodness[name].update(bootstrap_p_value=value, bootstrap_logs=config.bootstrap)
    lower = dict(zip(PARAMETERS, (b[0] for b in BOUNDS)))
    for table, of in ((estimates, lambda f: f.estimates), (branching, lambda f: f.branching)):
        for name, e in table.items():
            draws = np.array([(of(f)[name].value, of(f)[name].se) for f in fits])
            low, high = studentized_interval(e.value, e.se, draws[:, 0], draws[:, 1],
                                             config.level)
            if lower.get(name) is not None:
                low = max(low, lower[name])
            table[name] = dataclasses.replace(e, bootstrap_low=low, bootstrap_high=high)


def _free(x: np.ndarray) -> np.ndarray:
    """The parameters strictly inside their bounds."""
    out = np.ones(len(x), dtype=bool)
    for i, (lo, hi) in enumerate(BOUNDS):
        out[i] = not ((lo is not None and x[i] <= lo + 1e-7 * max(1.0, abs(lo)))
                      or (hi is not None and x[i] >= hi - 1e-7 * max(1.0, abs(hi))))
    return out


def newton_gain(ll: LogLikelihood, x: np.ndarray) -> float:
    """The log-likelihood a Newton step over the free parameters would gain at ``x``
    (``g' I^-1 g / 2``; infinite where the observed information is not positive definite)."""
    theta = torch.tensor(x, dtype=torch.float64, requires_grad=True)
    (grad,) = torch.autograd.grad(ll(theta), theta)
    free = _free(x)
    information = -torch.autograd.functional.hessian(ll, theta.detach()).numpy()[np.ix_(free, free)]
    g = grad.numpy()[free]
    if not free.any():
        return 0.0
    if np.linalg.eigvalsh(information).min() <= 0:
        return math.inf
    return float(0.5 * g @ np.linalg.solve(information, g))


def _observed_information(ll: LogLikelihood, theta: torch.Tensor, level: float
                          ) -> tuple[dict[str, Interval], np.ndarray, list[str], list[str]]:
    """Wald intervals from the inverse observed information of the parameters off their
    bounds; returns the estimates, the covariance, the parameters at a bound and warnings."""
    z = float(stats.norm.ppf(0.5 + level / 2))
    lower = [b[0] for b in BOUNDS]
    free = _free(theta.numpy())
    at_bound = [p for p, f in zip(PARAMETERS, free) if not f]
    information = -torch.autograd.functional.hessian(ll, theta).numpy()[np.ix_(free, free)]
    covariance = np.full((len(PARAMETERS), len(PARAMETERS)), np.nan)
    warnings = []
    if free.any() and np.linalg.eigvalsh(information).min() > 0:
        covariance[np.ix_(free, free)] = np.linalg.inv(information)
    else:
        warnings.append("the observed information is not positive definite: the log does not "
                        "identify every parameter (no standard errors)")
    if at_bound:
        warnings.append(f"{', '.join(at_bound)} at the bound of the parameter space (no Wald "
                        "interval for them; the others' intervals condition on it)")
    estimates = {}
    for i, name in enumerate(PARAMETERS):
        se = math.sqrt(covariance[i, i]) if np.isfinite(covariance[i, i]) else math.nan
        value = float(theta[i])
        estimates[name] = Interval(value, se, max(value - z * se, lower[i]), value + z * se)
    return estimates, covariance, at_bound, warnings


def _branching(ll: LogLikelihood, theta: torch.Tensor, covariance: np.ndarray,
               at_bound: list[str], level: float) -> dict[str, Interval]:
    """The two branching ratios with delta-method intervals."""
    z = float(stats.norm.ppf(0.5 + level / 2))
    free = np.array([p not in at_bound for p in PARAMETERS])

    def power_law(x):
        _, a, rho, beta = unpack(x)
        return spectral_radius(a) / (rho * (beta - 1.0))

    def mixture(x):
        _, a, rho, beta = unpack(x)
        return spectral_radius(a) * ll.kernel.integral(ll.kernel.weights(rho, beta))

    out = {}
    for name, ratio in (("power_law", power_law), ("mixture", mixture)):
        if name == "power_law" and float(theta[7]) <= 1.0:
            out[name] = Interval(math.inf, math.nan, math.nan, math.nan)  # infinite integral
            continue
        x = theta.clone().requires_grad_(True)
        value = ratio(x)
        (grad,) = torch.autograd.grad(value, x)
        grad = np.where(free, grad.numpy(), 0.0)
        var = float(grad @ np.where(np.isnan(covariance), 0.0, covariance) @ grad)
        se = math.sqrt(var) if var >= 0 and not np.isnan(covariance[free][:, free]).any() \
            else math.nan
        out[name] = Interval(value.item(), se, value.item() - z * se, value.item() + z * se)
    return out


def _branching_warnings(branching: dict[str, Interval], level: float) -> list[str]:
    """Warnings for an explosive estimate, or an interval that reaches 1."""
    pct, mixture, power = f"{100 * level:g}%", branching["mixture"], branching["power_law"]
    if not mixture.value < 1:
        return [(f"the branching ratio of the fitted mixture is {mixture.value:.4g} >= 1: the "
                 "fitted process is explosive; no parameter file (train, evaluate and solve "
                 "refuse it)")]
    out = []
    if not mixture.high < 1:
        out.append(f"the {pct} interval of the branching ratio reaches 1 ([{mixture.low:.4g}, "
                   f"{mixture.high:.4g}]): the log does not rule out an explosive process")
    if not power.value < 1:
        out.append(f"the power law's branching ratio is {power.value:.4g} >= 1 (beta = "
                   "kernel_beta <= 1 or close to it): the tail beyond the fit grid, which the "
                   "log does not see, would make the power law explosive, while the mixture "
                   f"the simulator runs has {mixture.value:.4g}; the parameter file sets "
                   "allow_explosive: true so that the commands take it")
    elif not power.high < 1:
        out.append(f"the {pct} interval of the power law's branching ratio reaches 1 "
                   f"([{power.low:.4g}, {power.high:.4g}]; its tail beyond the log's lags is "
                   "an extrapolation)")
    return out
