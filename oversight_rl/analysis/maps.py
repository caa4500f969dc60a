"""Delegation maps: what a policy does in each regime over the project quality and the recent
incident load, and the take-back rule read off them.

The load is set by *canonical incident histories*: ``k`` incidents of each type spread evenly
over the last ``window`` time units (ages ``(i + 1/2) window / k``, ``i = 0..k-1``), and no
incident before. Each history becomes

* the public filter bank by the recursion of the env's
  :class:`~oversight_rl.envs.transforms.HawkesFilterBank` (:func:`filter_update`), which is what
  a learned policy observes, and whose active filters are the state the simulator carries and
  the oracle reads;
* the intensities ``lambda^S, lambda^A`` by the simulator's own
  :meth:`~oversight_rl.physics.Simulator.intensity` (under the AI, effort ``eps``: the load's
  label ``L = lambda^S + lambda^A``);
* the recommendation error ``R`` at its mean given the history,
  ``R = r0 e^{-theta0 t} - E[M^A] sum_i e^{-theta0 age_i}`` over the action incidents (the
  jumps the simulator applies, the diffusion at its mean 0): the oracle reads ``R``, a learned
  policy under the AI reads the raw recommendation ``a*(t, X) + R``;
* the incident counts ``N^S = N^A = k`` (the history's own incidents).

A policy is any callable that writes ``"action"`` into a tensordict of observations (the
:class:`~oversight_rl.evaluation.Evaluator`'s contract); :func:`delegation_map` evaluates it on
every ``(t, regime, k, X)`` of a :class:`MapConfig`. The take-back rule (:meth:`DelegationMap.rule`)
calls a switch *likely* when ``1 - exp(-nu h) > 1/2`` for the horizon ``h = switch_horizon``,
i.e. ``nu > ln 2 / h``: under the AI, the smallest ``k`` at which the policy takes back
control; under the Human, the largest ``k`` at which it hands back. (Within one decision
interval, ``h = Delta = 0.05``, no switch can be likely: it would need ``nu > 13.9`` against
``nu_max = 4``.)
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import torch
from tensordict import TensorDict, TensorDictBase

from oversight_rl.common.checks import check_range
from oversight_rl.envs.factory import EnvSpec
from oversight_rl.envs.policy import Policy, as_policy
from oversight_rl.envs.transforms import OBSERVATIONS, PolicyObservation, filter_update
from oversight_rl.evaluation.evaluator import check_policy_observation
from oversight_rl.physics.params import ModelParams
from oversight_rl.physics.regimes import AI, HUMAN
from oversight_rl.physics.simulator import Simulator

REGIMES = {HUMAN: "Human", AI: "AI"}
CONTROLS = ("action", "effort", "switch_rate")  # the columns of a map's controls (a, e, nu)
NONE = -1  # a take-back or hand-back threshold that no load on the grid reaches


def _default_qualities() -> list[float]:
    return [round(-1.5 + 0.25 * i, 2) for i in range(21)]  # -1.5 .. 3.5, about 1%..99% of X


@dataclass
class MapConfig:
    """The ``maps`` config group: the grid of a delegation map and the take-back rule.

    Attributes:
        qualities: the project qualities ``X`` (increasing).
        loads: the largest ``k``; the maps use ``k = 0..loads`` incidents of each type.
        times: the decision times of the maps, each in ``[window, T)`` on the decision grid.
        window: the canonical histories' incidents lie in the last ``window`` time units.
        switch_horizon: a switch is likely when it happens within this time with probability
            above 1/2 at the committed rate: ``nu > ln 2 / switch_horizon``.
    """

    qualities: list[float] = field(default_factory=_default_qualities)
    loads: int = 8
    times: list[float] = field(default_factory=lambda: [1.0, 4.0, 7.5])
    window: float = 1.0
    switch_horizon: float = 1.0

    def __post_init__(self) -> None:
        check_range("maps.loads", self.loads, 1, 64, integer=True)
        check_range("maps.window", self.window, 0.0, low_open=True)
        check_range("maps.switch_horizon", self.switch_horizon, 0.0, low_open=True)
        for name in ("qualities", "times"):
            values = list(getattr(self, name))
            for v in values:
                check_range(f"maps.{name}", v)
            if not values or any(b <= a for a, b in itertools.pairwise(values)):
                raise ValueError(f"maps.{name}={values} is invalid; allowed: a non-empty "
                                 "increasing list of numbers")
            setattr(self, name, [float(v) for v in values])

    @property
    def threshold(self) -> float:
        """The switching intensity above which a switch is likely: ``ln 2 / switch_horizon``."""
        return math.log(2.0) / self.switch_horizon

    def check(self, params: ModelParams) -> None:
        """Raise ``ValueError`` unless the grid fits the model: times on the decision grid in
        ``[window, T)``, and a likely switch within reach of ``nu_max``."""
        step = params.decision_interval
        for t in self.times:
            if not (self.window <= t < params.horizon) or abs(t / step - round(t / step)) > 1e-9:
                raise ValueError(
                    f"maps.times contains {t}; allowed: decision times (multiples of "
                    f"{step:g}) in [maps.window, T) = [{self.window:g}, {params.horizon:g})")
        if self.threshold >= params.switch_rate_max:
            raise ValueError(
                f"maps.switch_horizon={self.switch_horizon:g} makes a likely switch need nu > "
                f"ln 2 / {self.switch_horizon:g} = {self.threshold:.3g}, beyond nu_max = "
                f"{params.switch_rate_max:g}; allowed: > "
                f"{math.log(2.0) / params.switch_rate_max:.4g}")


def canonical_history(loads: int, window: float, dtype=torch.float64
                      ) -> tuple[torch.Tensor, torch.Tensor]:
    """Ages and mask ``[loads + 1, 2, max(loads, 1)]`` of the canonical histories: for each
    ``k = 0..loads``, ``k`` incidents of each type at the ages ``(i + 1/2) window / k``.

    Examples:
        >>> ages, mask = canonical_history(2, 1.0)
        >>> ages[2, 0].tolist(), mask[1, 1].tolist()
        ([0.25, 0.75], [True, False])
    """
    k = torch.arange(loads + 1)
    slot = torch.arange(max(loads, 1))
    mask = slot[None, :] < k[:, None]
    ages = (slot[None, :] + 0.5).to(dtype) * window / k.clamp(min=1)[:, None].to(dtype)
    ages = torch.where(mask, ages, torch.zeros((), dtype=dtype))
    return ages[:, None, :].expand(-1, 2, -1).clone(), mask[:, None, :].expand(-1, 2, -1).clone()


@dataclass
class LoadStates:
    """The state of each canonical history (``k = 0..loads``, rows in that order).

    Attributes:
        ages, mask: the histories' incident ages ``[K, 2, S]``.
        filters: the public filter bank ``[K, 2, n_filters]`` (channel S first).
        active: the indices of the filters the simulator carries (non-zero kernel weight).
        intensity_ai: ``(lambda^S, lambda^A)`` ``[K, 2]`` under the AI (effort ``eps``).
        error_jumps: ``-E[M^A] sum e^{-theta0 age}`` over the action incidents ``[K]``.
    """

    ages: torch.Tensor
    mask: torch.Tensor
    filters: torch.Tensor
    active: torch.Tensor
    intensity_ai: torch.Tensor
    error_jumps: torch.Tensor

    @property
    def loads(self) -> torch.Tensor:
        return self.mask[:, 0].sum(-1)

    @property
    def total_intensity(self) -> torch.Tensor:
        """``L = lambda^S + lambda^A`` under the AI ``[K]``: the load in intensity units."""
        return self.intensity_ai.sum(-1)

    def bins(self, total_intensity: torch.Tensor) -> torch.Tensor:
        """The canonical ``k`` whose ``L`` is nearest to each ``total_intensity`` (edges at the
        midpoints between consecutive histories; ``L`` grows with ``k``)."""
        levels = self.total_intensity.to(total_intensity)
        edges = (levels[1:] + levels[:-1]) / 2
        return torch.bucketize(total_intensity, edges)


def load_states(spec: EnvSpec, config: MapConfig, simulator: Simulator | None = None) -> LoadStates:
    """The filters, intensities and mean error of the canonical histories of ``config``."""
    p = spec.params
    sim = simulator if simulator is not None else Simulator(p, spec.recommender, spec.dtype)
    ages, mask = canonical_history(config.loads, config.window)
    rates = torch.as_tensor(p.filter_rates, dtype=torch.float64)
    zeros = torch.zeros(len(ages), 2, len(rates), dtype=torch.float64)
    no_time = torch.zeros(len(ages), 1, dtype=torch.float64)
    filters = filter_update(zeros, no_time, ages, mask, rates)
    active = torch.as_tensor(sim.kernel.active, dtype=torch.long)
    effort = torch.full((len(ages),), p.ai_effort, dtype=sim.dtype)
    intensity = sim.intensity(filters[..., active].to(sim.dtype), effort).double()
    mean_mark = 0.5 * (p.action_mark_low + p.action_mark_high)
    decayed = torch.where(mask[:, 1], torch.exp(-p.error_reversion * ages[:, 1]), 0.0)
    return LoadStates(ages, mask, filters, active, intensity, -mean_mark * decayed.sum(-1))


def map_states(
    spec: EnvSpec, config: MapConfig, loads: LoadStates, time: float, regime: int,
    filters: bool = True,
) -> TensorDictBase:
    """The observations of every ``(k, X)`` of the grid at ``time`` in ``regime``, rows ordered
    ``k``-major, with the keys of the env's observation that policies read (``t``, ``quality``,
    ``regime``, ``incident_counts``, ``recommendation``, ``filters``, ``observation`` and
    ``("info", "recommendation_error")``, ``("info", "raw_recommendation")``; the observation
    is ``spec``'s, public or full). ``filters=False`` keeps the filter coordinates at
    zero, as the evaluator does for a policy trained without them."""
    p, dtype = spec.params, spec.dtype
    n_loads, n_x = len(loads.ages), len(config.qualities)
    rows = n_loads * n_x
    x = torch.tensor(config.qualities, dtype=torch.float64).repeat(n_loads)
    k = loads.loads.repeat_interleave(n_x).double()
    t = torch.full((rows,), float(time), dtype=torch.float64)
    error = p.r0 * math.exp(-p.error_reversion * time) + loads.error_jumps.repeat_interleave(n_x)
    raw = spec.recommender.action(t, x).double() + error
    bank = loads.filters.repeat_interleave(n_x, dim=0)
    if not filters:
        bank = torch.zeros_like(bank)

    def col(v: torch.Tensor) -> torch.Tensor:
        return v[:, None].to(dtype)

    td = TensorDict(
        {
            "t": col(t),
            "quality": col(x),
            "regime": torch.full((rows, 1), regime, dtype=torch.long),
            "incident_counts": torch.stack([k, k], dim=-1).to(dtype),
            "recommendation": col(raw if regime == AI else torch.zeros_like(raw)),
            "filters": bank.to(dtype),
            "info": {"recommendation_error": col(error), "raw_recommendation": col(raw)},
        },
        batch_size=[rows],
    )
    return PolicyObservation(OBSERVATIONS[spec.observation])(td)


@dataclass
class DelegationMap:
    """A policy's controls over the grid of a :class:`MapConfig`.

    Attributes:
        name: the policy's label.
        config: the grid and the rule's horizon.
        loads: the canonical histories' states.
        controls: ``(a, e, nu)`` ``[time, regime, k, X, 3]`` (float64; regime 0 Human, 1 AI).
    """

    name: str
    config: MapConfig
    loads: LoadStates
    controls: torch.Tensor

    def likely_switch(self) -> torch.Tensor:
        """Whether a switch is likely, ``nu > ln 2 / switch_horizon``, ``[time, regime, k, X]``."""
        return self.controls[..., 2] > self.config.threshold

    def rule(self) -> dict[str, torch.Tensor]:
        """The take-back rule ``[time, X]``: ``take_back``, the smallest ``k`` at which the
        AI-mode policy switches likely (``NONE`` if no ``k`` of the grid), and ``hand_back``,
        the largest ``k`` at which the Human-mode policy does (``NONE`` if none)."""
        likely = self.likely_switch()
        k = torch.arange(likely.shape[2])[None, :, None]
        ai, human = likely[:, AI], likely[:, HUMAN]
        big = likely.shape[2]
        take = torch.where(ai, k, big).amin(1)
        hand = torch.where(human, k, NONE).amax(1)
        return {"take_back": torch.where(take == big, NONE, take), "hand_back": hand}


def delegation_map(policy: Policy, spec: EnvSpec, config: MapConfig, name: str | None = None,
                   filters: bool | None = None) -> DelegationMap:
    """``policy``'s controls on every ``(t, regime, k, X)`` of ``config``.

    Args:
        policy: a callable writing ``"action"`` (physical ``(a, e, nu)``) into a tensordict.
        spec: the model (parameters, dtype, recommender) the policy acts in.
        config: the grid.
        name: the label (default: the policy's ``label``).
        filters: show the policy the filter bank (default: the policy's ``filters``).

    Examples:
        >>> from oversight_rl.evaluation.baselines import ConstantPolicy
        >>> grid = MapConfig(qualities=[0.0, 1.0], loads=2, times=[4.0])
        >>> m = delegation_map(ConstantPolicy(0.3, 0.4, 1.0), EnvSpec(), grid)
        >>> tuple(m.controls.shape), m.rule()["take_back"].tolist()
        ((1, 2, 3, 2, 3), [[0, 0]])
    """
    config.check(spec.params)
    policy = as_policy(policy)
    check_policy_observation(policy, spec)
    filters = policy.filters if filters is None else filters
    loads = load_states(spec, config)
    n_loads, n_x = len(loads.ages), len(config.qualities)
    out = torch.empty(len(config.times), 2, n_loads, n_x, 3, dtype=torch.float64)
    for i, t in enumerate(config.times):
        for regime in (HUMAN, AI):
            td = map_states(spec, config, loads, t, regime, filters)
            with torch.no_grad():
                action = policy(td).get("action")
            out[i, regime] = action.double().reshape(n_loads, n_x, 3)
    label = name or policy.label
    return DelegationMap(label, config, loads, out)


def rule_summary(dmap: DelegationMap) -> dict[str, float]:
    """The take-back and hand-back thresholds averaged over the ``(t, X)`` grid, with a
    threshold beyond the grid counted as one step beyond it (take-back ``loads + 1``,
    hand-back ``-1``), and the share of cells where it is beyond."""
    rule, top = dmap.rule(), dmap.controls.shape[2]
    take, hand = rule["take_back"], rule["hand_back"]
    return {
        "take_back_mean": float(torch.where(take == NONE, top, take).double().mean()),
        "take_back_none": float((take == NONE).double().mean()),
        "hand_back_mean": float(hand.double().mean()),
        "hand_back_none": float((hand == NONE).double().mean()),
    }


def rule_rows(maps: Sequence[DelegationMap]) -> list[dict]:
    """The take-back rule table: one row per ``(t, X)`` with each map's take-back and
    hand-back thresholds (``NONE``: not on the grid) and, for two maps, whether they agree."""
    config = maps[0].config
    rules = [m.rule() for m in maps]
    rows = []
    for i, t in enumerate(config.times):
        for j, x in enumerate(config.qualities):
            row = {"t": t, "X": x}
            for kind in ("take_back", "hand_back"):
                values = [int(r[kind][i, j]) for r in rules]
                row.update({f"{kind} {m.name}": v for m, v in zip(maps, values)})
                if len(values) == 2:
                    row[f"{kind} agree"] = values[0] == values[1]
            rows.append(row)
    return rows


def agreement(first: DelegationMap, second: DelegationMap) -> dict[str, float]:
    """The share of the ``(t, X)`` cells on which two maps' take-back (and hand-back)
    thresholds agree, and the share of the ``(t, regime, k, X)`` cells on which their switch
    decisions (likely or not) agree."""
    a, b = first.rule(), second.rule()
    return {
        "take_back": float((a["take_back"] == b["take_back"]).double().mean()),
        "hand_back": float((a["hand_back"] == b["hand_back"]).double().mean()),
        "switch_decision": float((first.likely_switch() == second.likely_switch()).double().mean()),
    }


def map_rows(dmap: DelegationMap) -> list[dict]:
    """The map in long form: one row per ``(t, regime, k, X)`` with ``L`` and ``(a, e, nu)``."""
    rows = []
    level = dmap.loads.total_intensity
    for i, t in enumerate(dmap.config.times):
        for regime, label in REGIMES.items():
            for k in range(dmap.controls.shape[2]):
                for j, x in enumerate(dmap.config.qualities):
                    a, e, nu = dmap.controls[i, regime, k, j].tolist()
                    rows.append({"method": dmap.name, "t": t, "regime": label, "k": k,
                                 "L_ai": round(float(level[k]), 6), "X": x,
                                 "action": a, "effort": e, "switch_rate": nu})
    return rows
