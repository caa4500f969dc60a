"""A calibrated time-rescaling check: the parametric bootstrap of the KS statistics
(docs/calibration.md). With estimated parameters the KS p-values are conservative (the fit
pulls the rescaled gaps towards uniform); the bootstrap simulates logs at the estimate under
the observed log's own supervision record (each stream's horizon, regimes and efforts), fits
each as the log was fitted and compares the log's KS statistics with theirs.

The incidents are simulated by Ogata's thinning of the continuous-time intensity

    lambda^i(t) = mu_i + (1 - e_bar(t)) sum_j A_ij sum_k w_k Z^{k,j}(t),

whose excitation only decays between incidents on a piece of constant effort, so the intensity
at the current time bounds it until the next incident or the piece's end.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from oversight_rl.calibration.log import IncidentLog, Stream


@dataclasses.dataclass(frozen=True)
class Process:
    """The continuous-time incident process: ``mu [2]``, ``A [2, 2]``, the mixture weights
    ``w [K]`` on the filter rates ``rates [K]`` and the AI's effort."""

    mu: np.ndarray
    excitation: np.ndarray
    weights: np.ndarray
    rates: np.ndarray
    ai_effort: float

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

    def simulate_log(self, log: IncidentLog, rng: np.random.Generator) -> IncidentLog:
        return IncidentLog(tuple(self.simulate(s, rng) for s in log.streams))


def bootstrap_p_values(observed: dict[str, float], process: Process, log: IncidentLog,
                       ks_of: Callable[[IncidentLog], dict[str, float]], replications: int,
                       seed: int) -> dict[str, float]:
    """Per type, ``(1 + #{b: KS_b >= KS_observed}) / (replications + 1)``, ``KS_b`` the
    statistics ``ks_of`` gives for logs simulated by ``process`` on ``log``'s record."""
    rng = np.random.default_rng(seed)
    exceed = dict.fromkeys(observed, 0)
    for _ in range(replications):
        simulated = ks_of(process.simulate_log(log, rng))
        for name, value in observed.items():
            exceed[name] += int(simulated[name] >= value)
    return {name: (1 + exceed[name]) / (replications + 1) for name in observed}
