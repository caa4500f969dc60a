"""Model parameters of the turbulent-oversight problem (docs/model.md section 2 and 3).

One dataclass, :class:`ModelParams`, holds every number of the model and of the numerical
protocol. Its defaults are the spec's baseline; it is also the Hydra schema of ``env.params``,
so ``env.params.excitation_scale=1.5`` on the command line overrides a field directly.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields

import numpy as np

KERNELS = ("mixture", "power_law")  # the simulator's kernel: the fitted mixture or the exact sum
CHANNELS = ("state", "action")  # incident types S and A, in this order everywhere
# the reward decomposition of docs/model.md section 8, signed so that the components sum to the
# reward
REWARD_COMPONENTS = (
    "running_benefit",
    "terminal_benefit",
    "human_cost",
    "ai_cost",
    "switching_rate_cost",
    "switch_fees",
    "qv_continuous_penalty",
    "qv_jump_penalty",
)


@dataclass
class ModelParams:
    """Every parameter of the model, the simulator protocol and the sensitivity multipliers.

    Fields are flat scalars so that each can be overridden from Hydra. Derived quantities
    (the excitation matrix after scaling, the human fixed cost after scaling, ...) are
    properties. Construction validates every field and raises ``ValueError`` naming the field
    and its allowed range (the command line's ``env.params`` goes through the same checks), and
    refuses an explosive incident process (branching ratio >= 1) unless ``allow_explosive``.
    NumPy scalars are accepted as numbers. The object is frozen once built: derive another
    with ``dataclasses.replace(p, excitation_scale=1.5)``, which checks again.

    Examples:
        >>> p = ModelParams(excitation_scale=1.5)
        >>> p.excitation_matrix.tolist()
        [[0.6000000000000001, 0.15000000000000002], [0.15000000000000002, 0.6000000000000001]]
        >>> p.decisions_per_episode, p.microsteps_per_decision
        (160, 5)
        >>> p.excitation_scale = 2.0
        Traceback (most recent call last):
        ...
        dataclasses.FrozenInstanceError: ModelParams is frozen; use
        dataclasses.replace(params, excitation_scale=...), which checks the new value
    """

    # time grid
    horizon: float = 8.0
    decision_interval: float = 0.05
    microstep: float = 0.01
    # initial state
    x0: float = 0.0
    r0: float = 0.0
    # control boxes
    action_max: float = 1.0
    effort_max: float = 1.0
    switch_rate_max: float = 4.0
    ai_effort: float = 0.01
    # project dynamics dX = (alpha - delta X) dt + sigma(alpha) dW0 + gamma(L) dW_AI - M^S dN^S
    delta: float = 0.18
    sigma0: float = 0.16
    sigma1: float = 0.04
    gamma0: float = 0.1
    gamma1: float = 1.1
    # running f(x) = running_linear x + running_tanh tanh(x - tanh_center), g likewise
    running_linear: float = 0.1
    running_tanh: float = 0.05
    terminal_linear: float = 1.2
    terminal_tanh: float = 0.6
    tanh_center: float = 1.0
    # operating costs c_0 = k0 + ka a^2 + ke e^2, c_1 = k_AI + a^2
    human_fixed_cost: float = 3.25
    human_action_cost: float = 0.75
    human_effort_cost: float = 1.25
    ai_fixed_cost: float = 1.5
    # penalties
    qv_penalty: float = 50.0  # eta; the objective subtracts (eta / 2) [X]_T
    switch_rate_cost: float = 0.30  # kappa; the objective subtracts (kappa / 2) nu^2 dt
    switch_fee: float = 0.20  # chi, per realised switch
    # Hawkes process: lambda^i = mu_i + (1 - e_bar) sum_j A_ij H^j
    baseline_state: float = 0.35
    baseline_action: float = 0.25
    excitation_ss: float = 0.4
    excitation_sa: float = 0.1
    excitation_as: float = 0.1
    excitation_aa: float = 0.4
    kernel_rho: float = 2.0
    kernel_beta: float = 1.5
    # spacing of the r-grid 0, step, ..., horizon of the kernel's least-squares fit: the decision
    # grid (161 points) gives the spec's 5 non-zero weights; a finer grid gives 6
    kernel_fit_step: float = 0.05
    # the intensity's kernel: "mixture" (the K-term fit, through the filters Z) or "power_law"
    # (the exact sum of phi over every stored incident of the path)
    kernel: str = "mixture"
    # incidents per channel that a path's history holds (kernel="power_law"); more invalidates
    # the path
    history_capacity: int = 64
    # marks: M^S ~ U[state_mark_low, state_mark_high], M^A ~ U[action_mark_low, action_mark_high]
    state_mark_low: float = 0.10
    state_mark_high: float = 0.45
    action_mark_low: float = 0.35
    action_mark_high: float = 0.85
    # recommendation error dR = -theta0 R dt + theta1 s(L) dW_R - M^A dN^A
    error_reversion: float = 2.0
    error_vol_scale: float = 2.0
    error_vol_base: float = 0.0125
    error_vol_gain: float = 0.0775
    error_vol_half: float = 0.75
    # filter grid beta_k = k * filter_rate_step, k = 1..n_filters
    n_filters: int = 20
    filter_rate_step: float = 0.25
    # simulator bounds (docs/model.md section 5)
    incident_thinning_bound: float = 32.0
    switch_thinning_bound: float = 4.0
    candidate_capacity: int = 10
    # sensitivity multipliers: A = s_A A0, k0 -> s_c k0, chi -> s_K chi
    excitation_scale: float = 1.0
    human_cost_scale: float = 1.0
    switch_fee_scale: float = 1.0
    # an explosive incident process (branching ratio >= 1) is refused unless this is set (to
    # study the thinning bound: its paths are flagged invalid)
    allow_explosive: bool = False

    def __post_init__(self) -> None:
        for name in fields(self):  # NumPy scalars (np.float32(1.5)) are numbers too
            value = getattr(self, name.name)
            if isinstance(value, numbers.Real) and not isinstance(value, (bool, int, float)):
                is_int = isinstance(value, numbers.Integral)
                object.__setattr__(self, name.name, int(value) if is_int else float(value))
        self._validate()
        object.__setattr__(self, "_frozen", True)

    def __setattr__(self, name: str, value) -> None:
        if getattr(self, "_frozen", False):
            raise dataclasses.FrozenInstanceError(
                f"ModelParams is frozen; use dataclasses.replace(params, {name}=...), which "
                "checks the new value"
            )
        object.__setattr__(self, name, value)

    def __delattr__(self, name: str) -> None:
        raise dataclasses.FrozenInstanceError("ModelParams is frozen")

    # ------------------------------------------------------------------ validation
    def _validate(self) -> None:
        positive = (
            "horizon", "decision_interval", "microstep", "action_max", "effort_max",
            "switch_rate_max", "delta", "kernel_rho", "kernel_beta", "error_reversion",
            "filter_rate_step", "kernel_fit_step", "incident_thinning_bound",
            "switch_thinning_bound", "error_vol_half",
        )  # fmt: skip
        non_negative = (
            "sigma0", "sigma1", "gamma0", "gamma1", "human_fixed_cost", "human_action_cost",
            "human_effort_cost", "ai_fixed_cost", "qv_penalty", "switch_rate_cost", "switch_fee",
            "baseline_state", "baseline_action", "excitation_ss", "excitation_sa",
            "excitation_as", "excitation_aa", "state_mark_low", "action_mark_low",
            "error_vol_scale", "error_vol_base", "error_vol_gain", "excitation_scale",
            "human_cost_scale", "switch_fee_scale",
        )  # fmt: skip
        if not isinstance(self.allow_explosive, bool):
            raise TypeError(
                f"ModelParams.allow_explosive must be true or false, got {self.allow_explosive!r}")
        if self.kernel not in KERNELS:
            raise ValueError(f"ModelParams.kernel={self.kernel!r} is not supported; allowed: "
                             f"{', '.join(KERNELS)}")
        for name in fields(self):
            value = getattr(self, name.name)
            if name.name in ("allow_explosive", "kernel"):
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise TypeError(
                    f"ModelParams.{name.name}={value!r} is not a number; allowed: a float "
                    f"(got {type(value).__name__})"
                )
            if not math.isfinite(value):
                raise ValueError(f"ModelParams.{name.name} must be finite, got {value!r}")
        for name in positive:
            _check(name, getattr(self, name) > 0, "(0, inf)", getattr(self, name))
        for name in non_negative:
            high = COST_MAX if name in COSTS else math.inf
            _check(name, 0 <= getattr(self, name) <= high, f"[0, {high:g}]", getattr(self, name))
        _check("ai_effort", 0 <= self.ai_effort <= 1, "[0, 1]", self.ai_effort)
        _check(
            "state_mark_high",
            self.state_mark_high > self.state_mark_low,
            f"(state_mark_low={self.state_mark_low}, inf)",
            self.state_mark_high,
        )
        _check(
            "action_mark_high",
            self.action_mark_high > self.action_mark_low,
            f"(action_mark_low={self.action_mark_low}, inf)",
            self.action_mark_high,
        )
        for name in ("n_filters", "candidate_capacity", "history_capacity"):
            value = getattr(self, name)
            _check(name, float(value).is_integer() and value >= 1, "integers >= 1", value)
        _check(
            "switch_rate_max",
            self.switch_rate_max <= self.switch_thinning_bound,
            f"(0, switch_thinning_bound={self.switch_thinning_bound}]",
            self.switch_rate_max,
        )
        _check(
            "microstep",
            _is_multiple(self.decision_interval, self.microstep),
            f"divisors of decision_interval={self.decision_interval}",
            self.microstep,
        )
        _check(
            "kernel_fit_step",
            _is_multiple(self.horizon, self.kernel_fit_step),
            f"divisors of horizon={self.horizon}",
            self.kernel_fit_step,
        )
        _check(
            "horizon",
            _is_multiple(self.horizon, self.decision_interval),
            f"whole multiples of decision_interval={self.decision_interval}",
            self.horizon,
        )
        if not self.allow_explosive:
            self.check_stable()

    # ------------------------------------------------------------------ derived quantities
    @property
    def microsteps_per_decision(self) -> int:
        return round(self.decision_interval / self.microstep)

    @property
    def decisions_per_episode(self) -> int:
        return round(self.horizon / self.decision_interval)

    @property
    def microsteps_per_episode(self) -> int:
        return self.microsteps_per_decision * self.decisions_per_episode

    @property
    def baseline(self) -> np.ndarray:
        """Baseline intensities ``(mu_S, mu_A)``."""
        return np.array([self.baseline_state, self.baseline_action])

    @property
    def excitation_matrix(self) -> np.ndarray:
        """``A = s_A * A0``; row = type of the future incident, column = triggering type."""
        a0 = np.array(
            [[self.excitation_ss, self.excitation_sa], [self.excitation_as, self.excitation_aa]]
        )
        return self.excitation_scale * a0

    @property
    def excitation_radius(self) -> float:
        """Spectral radius of the (scaled) excitation matrix."""
        return float(np.max(np.abs(np.linalg.eigvals(self.excitation_matrix))))

    @property
    def branching_ratio(self) -> float:
        """Spectral radius of the excitation matrix times the power-law kernel's integral
        ``int_0^inf (1 + rho r)^(-beta) dr = 1 / (rho (beta - 1))`` (infinite for beta <= 1):
        the mean number of incidents each incident triggers without effort. At or above 1 the
        Hawkes process is explosive (0.5 at baseline). It is the ratio of the ``power_law``
        kernel; the fitted mixture integrates to about 0.81 of the power law at baseline, so the
        ``mixture`` world's own ratio is smaller by that factor."""
        radius = self.excitation_radius
        if radius == 0.0:
            return 0.0
        if self.kernel_beta <= 1.0:
            return math.inf
        return radius / (self.kernel_rho * (self.kernel_beta - 1.0))

    def check_stable(self) -> None:
        """Raise ``ValueError`` with the number if the incident process is explosive."""
        ratio = self.branching_ratio
        if ratio >= 1.0:
            raise ValueError(
                f"ModelParams: the branching ratio is {ratio:.4g} >= 1 (spectral radius of the "
                f"excitation matrix {self.excitation_radius:.4g} x kernel integral "
                f"1/(rho (beta - 1)) with rho={self.kernel_rho}, "
                f"beta={self.kernel_beta}): the incident process is explosive and the paths "
                "would break the thinning bound; allowed: branching ratio < 1 (0.5 at baseline; "
                "allow_explosive=true to study the thinning bound)"
            )

    @property
    def human_fixed_cost_scaled(self) -> float:
        return self.human_cost_scale * self.human_fixed_cost

    @property
    def switch_fee_scaled(self) -> float:
        return self.switch_fee_scale * self.switch_fee

    @property
    def filter_rates(self) -> np.ndarray:
        """The public filter grid ``beta_k = k * filter_rate_step``, ``k = 1..n_filters``."""
        return self.filter_rate_step * np.arange(1, int(self.n_filters) + 1)

    @property
    def state_mark_second_moment(self) -> float:
        """``E[(M^S)^2]`` of the uniform state mark."""
        lo, hi = self.state_mark_low, self.state_mark_high
        return (lo * lo + lo * hi + hi * hi) / 3.0

    def running_reward(self, x):
        """``f(x)``; works on floats, NumPy arrays and tensors."""
        return self.running_linear * x + self.running_tanh * _tanh(x - self.tanh_center)

    def terminal_reward(self, x):
        """``g(x)``; works on floats, NumPy arrays and tensors."""
        return self.terminal_linear * x + self.terminal_tanh * _tanh(x - self.tanh_center)

    def to_dict(self) -> dict:
        return asdict(self)


def as_params(value: ModelParams | Mapping | None, name: str = "params") -> ModelParams:
    """``value`` as :class:`ModelParams`: itself, the baseline for None, or built (and checked)
    from a mapping of its fields (``{"excitation_scale": 1.5}``).

    Examples:
        >>> as_params({"excitation_scale": 1.5}).excitation_scale
        1.5
        >>> as_params({"excitaton_scale": 1.5})
        Traceback (most recent call last):
        ...
        ValueError: params.excitaton_scale is not a field of ModelParams; allowed: horizon, ...
    """
    if value is None:
        return ModelParams()
    if isinstance(value, ModelParams):
        return value
    if isinstance(value, Mapping):
        known = [f.name for f in fields(ModelParams)]
        unknown = [k for k in value if k not in known]
        if unknown:
            raise ValueError(
                f"{name}.{unknown[0]} is not a field of ModelParams; allowed: {', '.join(known)}")
        return ModelParams(**value)
    raise TypeError(
        f"{name} must be a ModelParams or a mapping of its fields, got {type(value).__name__}")


def _tanh(x):
    return x.tanh() if hasattr(x, "tanh") else np.tanh(x)


# the costs and their scales: the objective is about -100 at the defaults; a cost above 1e3 per
# unit time makes it 1e3 to 1e4 times larger, where float32 sums lose the third decimal that
# the reports print (docs/model.md 3)
COSTS = ("human_fixed_cost", "human_action_cost", "human_effort_cost", "ai_fixed_cost",
         "qv_penalty", "switch_rate_cost", "switch_fee", "human_cost_scale", "switch_fee_scale")
COST_MAX = 1e3


def _check(name: str, ok: bool, allowed: str, value) -> None:
    if not ok:
        raise ValueError(f"ModelParams.{name}={value!r} is out of range; allowed: {allowed}")


def _is_multiple(total: float, step: float) -> bool:
    ratio = total / step
    return abs(ratio - round(ratio)) < 1e-9 * max(1.0, ratio) and round(ratio) >= 1
