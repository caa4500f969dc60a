"""Incident logs simulated by the project's own simulator at known parameters, under a fixed
supervision schedule (the validation of docs/calibration.md and its tests).

Each stream is one episode of :class:`~oversight_rl.physics.simulator.Simulator` (float64)
under a schedule a team could have: a constant action, a Human effort that changes at given
times, and a constant switching intensity, so that the regime changes at random times that do
not depend on the incidents. The log records the realised regime intervals (switches take
effect at microstep ends, read from the interval's own switch draws) and each incident's time
(the interval's end minus the age the simulator reports); the simulator does not report marks,
so the log's marks are empty.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from oversight_rl.calibration.log import IncidentLog, Stream
from oversight_rl.common.checks import check_range, check_seed
from oversight_rl.physics.params import ModelParams
from oversight_rl.physics.regimes import HUMAN, initial_regimes
from oversight_rl.physics.simulator import Simulator

MAX_REPORTED = 32  # incidents per channel and decision interval before a path is invalid
# the example log that ships with the package (``python -m oversight_rl.calibrate
# example=incidents.csv`` copies it): ``simulate_log(ModelParams(), Schedule(), 200, seed=3)``
# written by ``write_log``, 200 streams of the baseline model
EXAMPLE = Path(__file__).with_name("example_incidents.csv")
EXAMPLE_SEED, EXAMPLE_STREAMS = 3, 200


@dataclass(frozen=True)
class Schedule:
    """A supervision schedule.

    Attributes:
        effort_changes: ``(time, effort)`` pairs: the Human effort from each time on (the first
            at 0; times on the decision grid).
        switch_rate: the switching intensity ``nu`` (constant).
        action: the Human action ``a`` (constant; it does not touch the incidents).
        initial_regime: ``"split"`` (the first half of the streams start Human), ``"human"``
            or ``"ai"``.
    """

    effort_changes: tuple[tuple[float, float], ...] = ((0.0, 0.3), (4.0, 0.7))
    switch_rate: float = 0.5
    action: float = 0.5
    initial_regime: str = "split"

    def effort_at(self, t: float) -> float:
        return [e for start, e in self.effort_changes if start <= t + 1e-12][-1]


def simulate_log(params: ModelParams, schedule: Schedule, streams: int, seed: int,
                 recommender=None, change_at: float | None = None,
                 changed: ModelParams | None = None) -> tuple[IncidentLog, int]:
    """``streams`` episodes under ``schedule``; returns the log of the valid ones and the
    number of invalid episodes (broken simulator bounds), which the log leaves out.

    ``change_at`` and ``changed`` make a log that the model does not describe: from the
    decision epoch ``change_at`` on, the episodes continue under the parameters ``changed``
    (the same kernel fit; a baseline that changes halfway, say)."""
    for name, value in (("params", params), ("changed", changed)):
        if not isinstance(value, ModelParams) and (value is not None or name == "params"):
            raise TypeError(f"{name}= is a {type(value).__name__}; allowed: a ModelParams")
    check_range("streams", streams, 1, integer=True)
    seed = check_seed("seed", seed)
    if schedule.effort_changes[0][0] != 0.0:
        raise ValueError("Schedule.effort_changes must start at time 0")
    sim = Simulator(params, recommender=recommender, dtype=torch.float64,
                    max_reported_incidents=MAX_REPORTED)
    later = sim
    if changed is not None:
        later = Simulator(changed, recommender=sim.recommender, dtype=torch.float64,
                          max_reported_incidents=MAX_REPORTED)
        if not np.array_equal(later.kernel.active, sim.kernel.active):
            raise ValueError("simulate_log: changed must keep the kernel fit's active rates")
    n, dt, steps = streams, params.microstep, sim.steps_per_decision
    state = sim.initial_state(torch.arange(n), initial_regimes(schedule.initial_regime, n), seed)
    regimes, efforts, times = [], [], []
    for k in range(params.decisions_per_episode):
        start = k * params.decision_interval
        if change_at is not None and start >= change_at - 1e-9:
            sim = later
        effort = schedule.effort_at(start)
        action = torch.tensor([schedule.action, effort, schedule.switch_rate],
                              dtype=torch.float64).expand(n, 3)
        flips = sim.noise_draws(state, action[:, 2]).flips  # [J, n], as advance draws them
        regime = state.regime.clone()
        for j in range(steps):
            regimes.append(regime.clone())
            efforts.append(effort)
            regime = torch.where(flips[j], 1 - regime, regime)
        state, outcome = sim.advance(state, action)
        end = start + params.decision_interval
        path, channel, slot = outcome.incident_mask.nonzero(as_tuple=True)
        times.append((path, end - outcome.incident_ages[path, channel, slot], channel))
    valid = ~state.invalid
    regimes = torch.stack(regimes).numpy()  # [microsteps, n]
    efforts = np.asarray(efforts)
    path = torch.cat([p for p, _, _ in times]).numpy()
    when = torch.cat([t for _, t, _ in times]).numpy()
    kind = torch.cat([c for _, _, c in times]).numpy()
    grid = np.round(np.arange(regimes.shape[0]) * dt, 12)  # the microstep starts
    out = []
    for i in np.flatnonzero(valid.numpy()):
        mine = path == i
        order = np.argsort(when[mine], kind="stable")
        # a piece starts where the regime changes, or the effort changes under the Human
        reg = regimes[:, i]
        eff = np.where(reg == HUMAN, efforts, np.nan)
        change = np.ones(len(grid), dtype=bool)
        change[1:] = (reg[1:] != reg[:-1]) | ((reg[1:] == HUMAN) & (eff[1:] != eff[:-1]))
        out.append(Stream(
            name=f"path{i}", horizon=params.horizon, times=when[mine][order],
            types=kind[mine][order], marks=np.full(int(mine.sum()), np.nan),
            starts=grid[change], regimes=reg[change], efforts=eff[change]))
    return IncidentLog(tuple(out)), int((~valid).sum())

