"""The parametric bootstrap (docs/calibration.md): logs simulated at the estimate under the
observed log's own supervision record (each stream's horizon, regimes and efforts), each fitted
as the log was. Their KS statistics calibrate the time-rescaling check (with estimated
parameters the plain KS p-values are conservative: the fit pulls the rescaled gaps towards
uniform); their estimates and standard errors give studentized (bootstrap-t) intervals.

The incidents are simulated by Ogata's thinning of the continuous-time intensity

    lambda^i(t) = mu_i + (1 - e_bar(t)) sum_j A_ij sum_k w_k Z^{k,j}(t),

whose excitation only decays between incidents on a piece of constant effort, so the intensity
at the current time bounds it until the next incident or the piece's end.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import TypeVar

import numpy as np

from oversight_rl.calibration.log import IncidentLog, Stream
from oversight_rl.physics.kernel import fit_kernel
from oversight_rl.physics.params import ModelParams

T = TypeVar("T")


@dataclasses.dataclass(frozen=True)
class Process:
    """The continuous-time incident process: ``mu [2]``, ``A [2, 2]``, the mixture weights
    ``w [K]`` on the filter rates ``rates [K]`` and the AI's effort."""

    mu: np.ndarray
    excitation: np.ndarray
    weights: np.ndarray
    rates: np.ndarray
    ai_effort: float

    @classmethod
    def of(cls, params: ModelParams) -> Process:
        """The process of ``params`` (the simulator's mixture fit of its kernel)."""
        return cls(np.array(params.baseline), params.excitation_matrix,
                   fit_kernel(params).weights, params.filter_rates, params.ai_effort)

    def simulate(self, stream: Stream, rng: np.random.Generator) -> Stream:
        """Incidents on ``stream``'s window under its supervision record (marks unknown)."""
        z = np.zeros((2, len(self.rates)))  # Z^{k,j}: per exciting type j, per rate k
        damping = 1.0 - stream.effective_effort(self.ai_effort)
        ends = np.append(stream.starts[1:], stream.horizon)
        times, types, t = [], [], 0.0
        for start, end, d in zip(stream.starts, ends, damping):
            z *= np.exp(-self.rates * (start - t))
            t = start
            while True:
                rate = self.mu + d * self.excitation @ (z @ self.weights)
                bound = rate.sum()
                gap = rng.exponential(1.0 / bound)
                z *= np.exp(-self.rates * min(gap, end - t))
                if t + gap >= end:
                    t = end
                    break
                t += gap
                rate = self.mu + d * self.excitation @ (z @ self.weights)
                u = rng.random() * bound
                if u < rate.sum():
                    kind = int(u >= rate[0])
                    times.append(t)
                    types.append(kind)
                    z[kind] += 1.0
        return dataclasses.replace(stream, times=np.asarray(times, dtype=float),
                                   types=np.asarray(types, dtype=int),
                                   marks=np.full(len(times), np.nan))

    def simulate_log(self, log: IncidentLog, rng: np.random.Generator,
                     microstep: float | None = None) -> IncidentLog:
        """Incidents on ``log``'s record: continuous time, or the simulator's discretisation."""
        if microstep is not None:
            return self.simulate_microsteps(log, rng, microstep)
        return IncidentLog(tuple(self.simulate(s, rng) for s in log.streams))

    def simulate_microsteps(self, log: IncidentLog, rng: np.random.Generator,
                            microstep: float) -> IncidentLog:
        """The simulator's discretisation (docs/model.md 5), all streams at once: on each
        microstep the intensity is frozen at its start (the filters of the incidents of earlier
        microsteps, the effort of the piece there), its counts are Poisson, and its incidents
        fall uniformly on it and excite only later microsteps. The record's pieces must start on
        the microstep grid (as the simulator's do)."""
        streams, dt = log.streams, microstep
        horizon = np.array([s.horizon for s in streams])
        steps = int(np.ceil(horizon.max() / dt - 1e-9))
        damping = np.zeros((steps, len(streams)))
        for i, s in enumerate(streams):
            cells = s.starts / dt
            if np.abs(cells - np.round(cells)).max() > 1e-6:
                raise ValueError(f"stream {s.name}: a supervision piece starts off the microstep "
                                 f"grid (microstep={dt}); the discretised bootstrap needs "
                                 "pieces on it (or calibration.microstep=null)")
            piece = np.searchsorted(np.round(cells), np.arange(steps), side="right") - 1
            damping[:, i] = (1.0 - s.effective_effort(self.ai_effort))[piece]
        z = np.zeros((len(streams), 2, len(self.rates)))
        decay = np.exp(-self.rates * dt)
        found = []  # (stream, time, type) of each microstep's incidents
        for m in range(steps):
            start = m * dt
            length = np.clip(horizon - start, 0.0, dt)
            rate = self.mu + damping[m][:, None] * ((z @ self.weights) @ self.excitation.T)
            counts = rng.poisson(rate * length[:, None])
            z *= decay
            if counts.any():
                where, kind = np.nonzero(counts)
                many = counts[where, kind]
                where, kind = np.repeat(where, many), np.repeat(kind, many)
                when = start + rng.random(len(where)) * length[where]
                np.add.at(z, (where, kind), np.exp(-self.rates * (start + dt - when)[:, None]))
                found.append((where, when, kind))
        where, when, kind = ((np.concatenate(a) for a in zip(*found)) if found else
                             (np.zeros(0, dtype=int), np.zeros(0), np.zeros(0, dtype=int)))
        order = np.lexsort((when, where))  # by stream, then time (stable)
        ends = np.cumsum(np.bincount(where, minlength=len(streams)))
        times, kinds = np.split(when[order], ends[:-1]), np.split(kind[order], ends[:-1])
        return IncidentLog(tuple(
            dataclasses.replace(s, times=t, types=k.astype(int), marks=np.full(len(t), np.nan))
            for s, t, k in zip(streams, times, kinds)))


def simulated_fits(process: Process, log: IncidentLog, fit_of: Callable[[IncidentLog], T],
                   replications: int, seed: int, microstep: float | None = None) -> list[T]:
    """``fit_of`` each of ``replications`` logs simulated by ``process`` on ``log``'s record
    (in continuous time, or on the ``microstep`` grid)."""
    rng = np.random.default_rng(seed)
    return [fit_of(process.simulate_log(log, rng, microstep)) for _ in range(replications)]


def p_values(observed: dict[str, float], simulated: list[dict[str, float]]) -> dict[str, float]:
    """Per type, ``(1 + #{b: KS_b >= KS_observed}) / (B + 1)`` over the ``B`` simulated logs'
    statistics."""
    return {name: (1 + sum(s[name] >= value for s in simulated)) / (len(simulated) + 1)
            for name, value in observed.items()}


def studentized_interval(value: float, se: float, values: np.ndarray, ses: np.ndarray,
                         level: float) -> tuple[float, float]:
    """The bootstrap-t interval ``[value - t_high se, value - t_low se]``: ``t_low`` and
    ``t_high`` are the ``k``-th smallest and largest of ``t_b = (value_b - value) / se_b`` over
    the simulated fits with a standard error, ``k = floor((B + 1)(1 - level) / 2)``; NaN where
    ``se`` is not finite or ``k < 1`` (too few fits for the level)."""
    finite = np.isfinite(values) & np.isfinite(ses) & (ses > 0)
    t = np.sort((values[finite] - value) / ses[finite])
    k = int(np.floor((len(t) + 1) * (1.0 - level) / 2.0 + 1e-9))
    if not np.isfinite(se) or k < 1:
        return np.nan, np.nan
    return value - t[-k] * se, value - t[k - 1] * se
