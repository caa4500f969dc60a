"""Maximum-likelihood calibration of the incident process from a log (docs/calibration.md):
the estimate (scipy's bounded quasi-Newton L-BFGS-B on the exact float64 likelihood and its
autograd gradient), standard errors from the observed information (the autograd Hessian), Wald
intervals, profile-likelihood intervals for the parameters asked for (the kernel shape by
default), the branching ratios with delta-method intervals on the log scale, and the
time-rescaling check; what the log does not identify, and whether the fit converged."""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Callable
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
from oversight_rl.calibration.likelihood import (
    PARAMETERS,
    LogLikelihood,
    from_vector,
    model_of,
    to_vector,
    unpack,
)
from oversight_rl.calibration.log import IncidentLog
from oversight_rl.calibration.profile import profile_interval
from oversight_rl.common.checks import SEED_MAX, check_range
from oversight_rl.physics.params import ModelParams

logger = logging.getLogger(__name__)

# the optimiser's box: mu > 0 (an incident needs a positive intensity), A >= 0, and a kernel
# shape wide enough for any log the mixture's rates (0.25 to 5) can tell apart; a short log
# can prefer the power law's exponential limit (rho -> 0, beta -> inf, rho beta fixed), which
# the estimate then approaches on beta's upper bound
BOUNDS = {"baseline_state": (1e-9, None), "baseline_action": (1e-9, None),
          "excitation_ss": (0.0, None), "excitation_sa": (0.0, None),
          "excitation_as": (0.0, None), "excitation_aa": (0.0, None),
          "kernel_rho": (1e-3, 1e2), "kernel_beta": (0.05, 50.0)}
BOX = [BOUNDS[name] for name in PARAMETERS]  # in the order of the parameter vector
# converged when the Newton step from the estimate would gain less than this much
# log-likelihood (the estimate within 0.14 standard errors of the maximum along the worst
# direction; the refit's kinks keep the gradient from vanishing exactly)
NEWTON_GAIN = 0.01
PROGRESS_SECONDS = 5.0  # between the optimiser's progress lines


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
        time_unit: the log's time unit in the model's (the kernel's filter rates and fit grid
            are in model units): a log's times and horizons are multiplied by it, e.g.
            ``1/3600`` for a log in seconds when a model unit is an hour.
        max_iterations: the optimiser's iteration limit.
        bootstrap: logs simulated at the estimate for the KS check's bootstrap p-values and
            the bootstrap-t intervals (0: none; each is one more fit, without profiles).
        bootstrap_seed: the seed of those simulations.
        write_unreliable: write the parameter file even when the fit did not converge or
            the log does not identify every parameter (the reasons go in its header); by
            default the command then writes no parameter file and exits 1.
    """

    level: float = 0.9
    profile: list[str] = field(default_factory=lambda: ["kernel_rho", "kernel_beta"])
    microstep: float | None = None
    max_iterations: int = 2000
    bootstrap: int = 0
    bootstrap_seed: int = 0
    time_unit: float = 1.0
    write_unreliable: bool = False

    def __post_init__(self) -> None:
        check_range("calibration.level", self.level, 0.0, 1.0, low_open=True, high_open=True)
        check_range("calibration.max_iterations", self.max_iterations, 1, integer=True)
        if self.microstep is not None:
            check_range("calibration.microstep", self.microstep, 0.0, low_open=True)
        check_range("calibration.time_unit", self.time_unit, 0.0, low_open=True)
        if not isinstance(self.write_unreliable, bool):
            raise TypeError(f"calibration.write_unreliable: {self.write_unreliable!r}; allowed: "
                            "true or false")
        check_range("calibration.bootstrap", self.bootstrap, 0, integer=True)
        check_range("calibration.bootstrap_seed", self.bootstrap_seed, 0, SEED_MAX, integer=True)
        for name in self.profile:
            if name not in PARAMETERS:
                raise ValueError(f"calibration.profile: {name!r} is not an estimated "
                                 f"parameter; allowed: {', '.join(PARAMETERS)}")

    def check_model(self, base: ModelParams) -> None:
        """Refuse a ``microstep`` that is not ``base``'s (the simulator's discretisation is the
        only one the microstep likelihood describes)."""
        if self.microstep is not None and not math.isclose(self.microstep, base.microstep,
                                                           rel_tol=1e-9):
            raise ValueError(f"calibration.microstep: {self.microstep!r} is not the simulator's "
                             f"microstep (env.params.microstep={base.microstep!r}); allowed: "
                             f"null (continuous time, for a real log) or {base.microstep!r} "
                             "(the exact likelihood of the simulator's logs)")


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
        unidentified: the parameters the log does not identify (the likelihood does not depend
            on them near the estimate: their values are the optimiser's starting point).
        covariance: the inverse observed information ``[8, 8]`` (NaN rows at a bound).
        branching: the branching ratio as ``ModelParams`` computes it (spectral radius of
            ``A`` times the power law's integral ``1 / (rho (beta - 1))``) and of the fitted
            mixture (times ``sum_k w_k / beta_k``, what the simulator runs).
        goodness: per type (``state``, ``action``) the time-rescaling KS statistic, p-value and
            number of gaps; ``rescaled`` the uniformised gaps.
        params: ``base`` with the fitted parameters (None if they are explosive).
        warnings: what needs the user's attention: the reasons the estimates are no model
            (``unreliable``), an explosive fitted mixture, or a branching-ratio interval of
            the mixture (what the simulator runs) that reaches 1.
        unreliable: why the estimates are not a model to train on (no convergence, a
            parameter the log does not identify); empty for a usable fit.
        notes: what the table adds for the reader (a parameter at its bound, the power law's
            tail beyond the log's lags).
    """

    estimates: dict[str, Interval]
    at_bound: list[str]
    unidentified: list[str]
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
    unreliable: list[str]
    notes: list[str]

    def vector(self) -> np.ndarray:
        """The estimate as a parameter vector (:func:`~.likelihood.to_vector`)."""
        return to_vector({name: e.value for name, e in self.estimates.items()})


def start_point(log: IncidentLog, base: ModelParams) -> np.ndarray:
    """Where the optimiser starts: half the mean rate of each type as its baseline, a weak
    excitation (0.2 on the diagonal, 0.05 off it) and ``base``'s kernel shape."""
    rate = np.maximum(log.counts() / log.observed_time(), 1e-3)
    return to_vector({"baseline_state": 0.5 * rate[0], "baseline_action": 0.5 * rate[1],
                      "excitation_ss": 0.2, "excitation_sa": 0.05, "excitation_as": 0.05,
                      "excitation_aa": 0.2, "kernel_rho": base.kernel_rho,
                      "kernel_beta": base.kernel_beta})


def spectral_radius(a: torch.Tensor) -> torch.Tensor:
    """The larger eigenvalue of a non-negative 2 x 2 matrix (differentiable)."""
    half_gap = 0.5 * (a[0, 0] - a[1, 1])
    return 0.5 * (a[0, 0] + a[1, 1]) + torch.sqrt(half_gap * half_gap + a[0, 1] * a[1, 0])


class Maximiser:
    """L-BFGS-B on ``-log L / n`` with the autograd gradient, under any bounds; ``progress``
    receives ``(iteration, log L)`` after each iteration of :meth:`run`."""

    def __init__(self, ll: LogLikelihood, max_iterations: int,
                 progress: Callable[[int, float], None] | None = None) -> None:
        self.ll, self.max_iterations, self.progress = ll, max_iterations, progress
        self.scale = max(len(ll.hist.times), 1)
        self.iterations = 0  # over every run

    def objective(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        theta = torch.tensor(x, dtype=torch.float64, requires_grad=True)
        value = -self.ll(theta) / self.scale
        if not torch.isfinite(value):
            return math.inf, np.zeros_like(x)
        (grad,) = torch.autograd.grad(value, theta)
        return value.item(), grad.numpy()

    def run(self, start: np.ndarray, bounds, ftol: float = 1e-14) -> optimize.OptimizeResult:
        def step(intermediate_result: optimize.OptimizeResult) -> None:  # scipy's name
            self.iterations += 1
            self.progress(self.iterations, -intermediate_result.fun * self.scale)

        return optimize.minimize(self.objective, start, jac=True, method="L-BFGS-B",
                                 bounds=bounds, callback=step if self.progress else None,
                                 options={"maxiter": self.max_iterations, "ftol": ftol,
                                          "gtol": 1e-9})

    def __call__(self, start: np.ndarray, bounds) -> tuple[float, np.ndarray]:
        """``(max log L, argmax)`` under ``bounds`` (the profile's constrained fits, to
        about 1e-7 in log-likelihood per incident: far below the chi-square threshold)."""
        result = self.run(start, bounds, ftol=1e-11)
        return -result.fun * self.scale, result.x


class _Progress:
    """What the fit is doing, logged at once for each stage and every few seconds within the
    optimiser (silent for the bootstrap's refits)."""

    def __init__(self, say: Callable[..., None] | None) -> None:
        self.say, self.last = say, time.perf_counter()

    def stage(self, message: str, *args) -> None:
        if self.say:
            self.say(message, *args)
            self.last = time.perf_counter()

    def iteration(self, k: int, value: float) -> None:
        if self.say and time.perf_counter() - self.last >= PROGRESS_SECONDS:
            self.stage("  %d optimiser iterations so far (log-likelihood of the current fit "
                       "%.6g)", k, value)

    def callback(self) -> Callable[[int, float], None] | None:
        return self.iteration if self.say else None


def calibrate(log: IncidentLog, base: ModelParams | None = None,
              config: CalibrationConfig | None = None) -> Calibration:
    """The maximum-likelihood calibration of ``log``.

    Args:
        log: the incident log (in the unit ``config.time_unit``).
        base: the model whose fit grid, filter rates and AI-regime effort the likelihood uses,
            and whose other parameters the fitted ``params`` keep (the baseline if None).
        config: level, profiled parameters, iteration limit, time unit.

    Raises:
        ValueError: for a ``config.microstep`` that is not ``base``'s.
        TypeError: naming the argument, for a ``log``, ``base`` or ``config`` of another type
            (a file name for the log, a dict for the settings).

    Examples:
        >>> from oversight_rl.calibration.simulate import Schedule, simulate_log
        >>> log, _ = simulate_log(ModelParams(), Schedule(), streams=64, seed=3)
        >>> fit = calibrate(log, config=CalibrationConfig(profile=[]))
        >>> fit.converged, fit.unreliable, sorted(fit.goodness)
        (True, [], ['action', 'state'])
    """
    for name, value, kind, allowed in (
            ("log", log, IncidentLog, "an IncidentLog (read_log(path) reads a file)"),
            ("base", base, ModelParams, "a ModelParams or None"),
            ("config", config, CalibrationConfig, "a CalibrationConfig or None")):
        if not isinstance(value, kind) and (value is not None or name == "log"):
            raise TypeError(f"{name}= is a {type(value).__name__}; allowed: {allowed}")
    return _calibrate(log, base or ModelParams(), config or CalibrationConfig(),
                      _Progress(logger.info))


def _calibrate(incidents: IncidentLog, base: ModelParams, config: CalibrationConfig,
               progress: _Progress) -> Calibration:
    config.check_model(base)
    start = time.perf_counter()
    incidents = incidents.rescaled(config.time_unit)
    progress.stage("the log's histories (one pass over its %d streams)", len(incidents.streams))
    ll = LogLikelihood.of(incidents, base, config.microstep)
    maximiser = Maximiser(ll, config.max_iterations, progress.callback())
    progress.stage("maximising the likelihood over %d parameters (L-BFGS-B)", len(PARAMETERS))
    result = maximiser.run(start_point(incidents, base), BOX)
    grad, information = _curvature(ll, result.x)
    gain = newton_gain(grad, information, _free(result.x, information))
    if not gain < NEWTON_GAIN:  # a line search stopped on a kink of the refit: once more
        progress.stage("restarting from where the optimiser stopped (a Newton step would "
                       "gain %.3g)", gain)
        result = maximiser.run(result.x, BOX)
        grad, information = _curvature(ll, result.x)
        gain = newton_gain(grad, information, _free(result.x, information))
    progress.stage("stopped after %d iterations: %s", result.nit, result.message)
    theta = torch.tensor(result.x, dtype=torch.float64)
    top = float(ll(theta))
    estimates, covariance, at_bound, unidentified, warnings = _observed_information(
        information, result.x, config.level)
    for name in config.profile:
        if name in unidentified:
            continue
        progress.stage("profile-likelihood interval of %s (constrained fits)", name)
        i = PARAMETERS.index(name)
        step = estimates[name].se if math.isfinite(estimates[name].se) else 0.1 * result.x[i]
        low, high = profile_interval(maximiser, result.x, top, i, BOX, step, config.level)
        estimates[name] = dataclasses.replace(estimates[name], profile_low=low, profile_high=high)
    branching = _branching(ll, theta, covariance, at_bound, unidentified, config.level)
    converged = gain < NEWTON_GAIN
    unreliable = []
    if not converged:
        why = (f"a Newton step would still gain {gain:.3g} in log-likelihood"
               if math.isfinite(gain) else "the observed information is not positive definite "
               "where it stopped: the log holds too little to locate a maximum")
        unreliable.append(f"the optimiser did not converge ({result.message}; {why}): the "
                          "estimates are not a maximum")
    if unidentified:
        unreliable.append(
            f"the log does not identify {', '.join(unidentified)}: the likelihood does not "
            "depend on them near the estimate (a type without incidents, or no excitation "
            "that effort below 1 lets through), so their values are the optimiser's starting "
            "point, not estimates")
    mixture_warnings, notes = _branching_messages(branching, config.level)
    if at_bound:
        notes.insert(0, f"{', '.join(at_bound)} at the bound of the parameter space (no Wald "
                     "interval for them; the others' intervals condition on it)")
    params = None
    if branching["mixture"].value < 1:  # what the simulator runs is not explosive
        explosive_tail = not branching["power_law"].value < 1
        params = model_of(base, result.x,
                          allow_explosive=base.allow_explosive or explosive_tail)
    progress.stage("time-rescaling check")
    goodness, rescaled = time_rescaling(ll, theta)
    if config.bootstrap:
        _bootstrap(goodness, estimates, branching, incidents, base, config, result.x, progress)
    return Calibration(
        estimates=estimates, at_bound=at_bound, unidentified=unidentified,
        covariance=covariance, branching=branching, goodness=goodness, rescaled=rescaled,
        log_likelihood=top, level=config.level,
        incidents=[int(c) for c in incidents.counts()], streams=len(incidents.streams),
        observed_time=incidents.observed_time(), fit_seconds=time.perf_counter() - start,
        converged=converged, optimiser=f"{result.message} (Newton gain {gain:.2g})",
        iterations=int(result.nit), params=params,
        warnings=[*unreliable, *warnings, *mixture_warnings], unreliable=unreliable,
        notes=notes)


def _bootstrap(goodness: dict[str, dict], estimates: dict[str, Interval],
               branching: dict[str, Interval], log: IncidentLog, base: ModelParams,
               config: CalibrationConfig, x: np.ndarray, progress: _Progress) -> None:
    """Adds each type's bootstrap p-value to ``goodness`` and the bootstrap-t interval to each
    estimate and branching ratio (see :mod:`.bootstrap`); ``log`` in model time units."""
    process = Process.of(model_of(base, x, allow_explosive=True))
    refit = dataclasses.replace(config, profile=[], bootstrap=0, time_unit=1.0)
    done = [0]

    def fit_of(simulated: IncidentLog) -> Calibration:
        done[0] += 1
        progress.stage("bootstrap log %d of %d", done[0], config.bootstrap)
        return _calibrate(simulated, base, refit, _Progress(None))

    fits = simulated_fits(process, log, fit_of, config.bootstrap, config.bootstrap_seed,
                          config.microstep)
    observed = {k: g["ks"] for k, g in goodness.items() if g["gaps"]}
    p = p_values(observed, [{k: f.goodness[k]["ks"] for k in observed} for f in fits])
    for name, value in p.items():
        goodness[name].update(bootstrap_p_value=value, bootstrap_logs=config.bootstrap)
    for table, of in ((estimates, lambda f: f.estimates), (branching, lambda f: f.branching)):
        for name, e in table.items():
            draws = np.array([(of(f)[name].value, of(f)[name].se) for f in fits])
            low, high = studentized_interval(e.value, e.se, draws[:, 0], draws[:, 1],
                                             config.level)
            lower = BOUNDS.get(name, (None, None))[0]
            if lower is not None:
                low = max(low, lower)
            table[name] = dataclasses.replace(e, bootstrap_low=low, bootstrap_high=high)


def _curvature(ll: LogLikelihood, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The gradient of ``log L`` at ``x`` and the observed information (minus its Hessian)."""
    theta = torch.tensor(x, dtype=torch.float64, requires_grad=True)
    (grad,) = torch.autograd.grad(ll(theta), theta)
    return grad.numpy(), -torch.autograd.functional.hessian(ll, theta.detach()).numpy()


def _off_bound(x: np.ndarray) -> np.ndarray:
    """The parameters strictly inside their bounds."""
    out = np.ones(len(x), dtype=bool)
    for i, (lo, hi) in enumerate(BOX):
        out[i] = not ((lo is not None and x[i] <= lo + 1e-7 * max(1.0, abs(lo)))
                      or (hi is not None and x[i] >= hi - 1e-7 * max(1.0, abs(hi))))
    return out


def _flat(information: np.ndarray) -> np.ndarray:
    """The parameters the log-likelihood does not depend on near the estimate: their row of
    the observed information is zero (exactly, as it is when no incident of the log lets them
    act: a type without incidents, or every excitation damped by effort 1)."""
    return ~np.any(information != 0.0, axis=1)


def _free(x: np.ndarray, information: np.ndarray) -> np.ndarray:
    """The parameters the observed information applies to: off their bounds and identified."""
    return _off_bound(x) & ~_flat(information)


def newton_gain(grad: np.ndarray, information: np.ndarray, free: np.ndarray) -> float:
    """The log-likelihood a Newton step over the ``free`` parameters would gain
    (``g' I^-1 g / 2``; infinite where their observed information is not positive
    definite)."""
    if not free.any():
        return 0.0
    sub, g = information[np.ix_(free, free)], grad[free]
    if np.linalg.eigvalsh(sub).min() <= 0:
        return math.inf
    return float(0.5 * g @ np.linalg.solve(sub, g))


def _observed_information(information: np.ndarray, x: np.ndarray, level: float
                          ) -> tuple[dict[str, Interval], np.ndarray, list[str], list[str],
                                     list[str]]:
    """Wald intervals from the inverse observed information of the identified parameters off
    their bounds; returns the estimates, the covariance, the parameters at a bound, those the
    log does not identify and warnings."""
    z = float(stats.norm.ppf(0.5 + level / 2))
    lower = [b[0] for b in BOX]
    flat = _flat(information) & _off_bound(x)
    free = _free(x, information)
    at_bound = [p for p, f in zip(PARAMETERS, _off_bound(x)) if not f]
    unidentified = [p for p, f in zip(PARAMETERS, flat) if f]
    sub = information[np.ix_(free, free)]
    covariance = np.full((len(PARAMETERS), len(PARAMETERS)), np.nan)
    warnings = []
    if free.any() and np.linalg.eigvalsh(sub).min() > 0:
        covariance[np.ix_(free, free)] = np.linalg.inv(sub)
    elif free.any():
        warnings.append("the observed information is not positive definite: the log does not "
                        "identify every parameter (no standard errors)")
    estimates = {}
    for i, (name, value) in enumerate(from_vector(x).items()):
        se = math.sqrt(covariance[i, i]) if np.isfinite(covariance[i, i]) else math.nan
        estimates[name] = Interval(value, se, max(value - z * se, lower[i]), value + z * se)
    return estimates, covariance, at_bound, unidentified, warnings


def _branching(ll: LogLikelihood, theta: torch.Tensor, covariance: np.ndarray,
               at_bound: list[str], unidentified: list[str], level: float
               ) -> dict[str, Interval]:
    """The two branching ratios with delta-method intervals on the log scale (the ratios are
    positive: ``value * exp(-+ z se / value)``, which never ends below 0); no standard error
    when the log does not identify a parameter."""
    z = float(stats.norm.ppf(0.5 + level / 2))
    free = np.array([p not in at_bound and p not in unidentified for p in PARAMETERS])

    def power_law(x):
        _, a, rho, beta = unpack(x)
        return spectral_radius(a) / (rho * (beta - 1.0))

    def mixture(x):
        _, a, rho, beta = unpack(x)
        return spectral_radius(a) * ll.kernel.integral(ll.kernel.weights(rho, beta))

    out = {}
    for name, ratio in (("power_law", power_law), ("mixture", mixture)):
        if name == "power_law" and float(unpack(theta)[3]) <= 1.0:
            out[name] = Interval(math.inf, math.nan, math.nan, math.nan)  # infinite integral
            continue
        x = theta.clone().requires_grad_(True)
        value = ratio(x)
        (grad,) = torch.autograd.grad(value, x)
        grad = np.where(free, grad.numpy(), 0.0)
        var = float(grad @ np.where(np.isnan(covariance), 0.0, covariance) @ grad)
        known = not unidentified and not np.isnan(covariance[free][:, free]).any()
        se = math.sqrt(var) if var >= 0 and known else math.nan
        v = value.item()
        spread = math.exp(z * se / v) if v > 0 else math.nan
        out[name] = Interval(v, se, v / spread, v * spread)
    return out


def _branching_messages(branching: dict[str, Interval], level: float
                        ) -> tuple[list[str], list[str]]:
    """Warnings for the fitted mixture (what the simulator runs): explosive, or an interval
    that reaches 1; notes for the power law's ratio, whose tail beyond the log's lags is an
    extrapolation that the simulator does not run (an interval without a standard error, NaN,
    says nothing)."""
    pct, mixture, power = f"{100 * level:g}%", branching["mixture"], branching["power_law"]
    if not mixture.value < 1:
        return [(f"the branching ratio of the fitted mixture is {mixture.value:.4g} >= 1: the "
                 "fitted process is explosive; no parameter file (train, evaluate and solve "
                 "refuse it)")], []
    warnings, notes = [], []
    if mixture.high >= 1:
        warnings.append(f"the {pct} interval of the branching ratio reaches 1 "
                        f"([{mixture.low:.4g}, {mixture.high:.4g}]): the log does not rule out "
                        "an explosive process")
    if not power.value < 1:
        notes.append(f"the power law's branching ratio is {power.value:.4g} >= 1 (beta = "
                     "kernel_beta <= 1 or close to it): the tail beyond the fit grid, which the "
                     "log does not see, would make the power law explosive, while the mixture "
                     f"the simulator runs has {mixture.value:.4g}; the parameter file sets "
                     "allow_explosive: true so that the commands take it")
    elif power.high >= 1:
        notes.append(f"the {pct} interval of the power law's branching ratio reaches 1 "
                     f"([{power.low:.4g}, {power.high:.4g}]): its tail beyond the log's lags "
                     "is an extrapolation; the simulator runs the mixture")
    return warnings, notes
