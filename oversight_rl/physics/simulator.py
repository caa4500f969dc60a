"""The microstep protocol of docs/model.md section 5, in plain tensors.

:class:`Simulator` advances a batch of paths over one decision interval: frozen coefficients per
microstep, exact exponential (OU) integration of ``X``, ``R`` and the filters, thinning of the
incident candidates with age-decayed jump effects at the microstep end, relaxed switching at the
microstep end, quadratic-variation accounting and the interval reward with its eight components.
No TensorDict is built here; :class:`~oversight_rl.envs.TurbulentOversightEnv` wraps it.

Internally the simulator carries only the *active* filters (non-zero kernel weight): the others
never change an intensity. The public 40-filter bank is rebuilt by the
:class:`~oversight_rl.envs.transforms.HawkesFilterBank` transform from the reported incident ages.
With ``params.kernel="power_law"`` the intensity is instead the exact sum of the power-law kernel
over the path's stored incident times (the filters still evolve, unused by the intensity).
"""

from __future__ import annotations

import math
import warnings
import weakref
from dataclasses import dataclass, fields

import numpy as np
import torch
from scipy.stats import poisson

from oversight_rl.physics import compiled
from oversight_rl.physics.intervals import IntervalSteps, _IntervalEnd
from oversight_rl.physics.kernel import fit_kernel
from oversight_rl.physics.network import Network
from oversight_rl.physics.noise import CommonNoise, box_muller, hash_to_uniform
from oversight_rl.physics.params import ModelParams
from oversight_rl.physics.recommender import NominalRecommender
from oversight_rl.physics.regimes import AI, HUMAN

MICROSTEPS = ("eager", "compiled")


@dataclass
class SimState:
    """Per-path state of a batch of paths (every tensor has the batch as first dimension).

    Tensors are replaced, never modified in place, so that a tensor handed out in an
    observation keeps its value.
    """

    x: torch.Tensor  # project quality X
    r: torch.Tensor  # recommendation error R
    z: torch.Tensor  # active filters Z^{k,j}, [n, 2, K_active]
    recommendation: torch.Tensor  # raw AI recommendation a*(t, X) + R
    regime: torch.Tensor  # 0 Human, 1 AI (long)
    counts: torch.Tensor  # incident counts N^S, N^A, [n, 2]
    qv: torch.Tensor  # realised quadratic variation [X]_t
    microstep: torch.Tensor  # microsteps elapsed in the episode (long)
    episode: torch.Tensor  # episodes started by this path since the seed was set (long)
    key: torch.Tensor  # noise key of (seed, path id, episode)
    invalid: torch.Tensor  # path broke the thinning bound or a candidate capacity (bool)
    history: torch.Tensor  # [n, 2, C] past incident times (power_law; -inf: free; C=0: mixture)

    def where(self, mask: torch.Tensor, other: SimState) -> SimState:
        """A state with ``other``'s rows where ``mask`` and this state's rows elsewhere."""
        merged = {}
        for f in fields(self):
            mine, theirs = getattr(self, f.name), getattr(other, f.name)
            m = mask.view(-1, *([1] * (mine.dim() - 1)))
            merged[f.name] = torch.where(m, theirs, mine)
        return SimState(**merged)


_LOOKUPS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()  # recommender -> lookups


class RecommenderLookup:
    """``a*(t_m, x)`` at the microstep times ``t_m = m dt``, fast enough for the inner loop.

    The recommender's bilinear table is interpolated in time to the microstep times once; at
    run time only the linear interpolation in ``x`` (one gather of value-and-slope pairs) and
    the affine-tail action outside the table remain. The result equals
    ``recommender.action(t_m, x)`` up to rounding.
    """

    def __init__(
        self, recommender: NominalRecommender, params: ModelParams, dtype: torch.dtype, device
    ) -> None:
        steps = params.microsteps_per_episode + 1
        t = torch.arange(steps, dtype=torch.float64) * params.microstep
        grid = recommender.x_grid.to(torch.float64)
        rows = recommender.action(t[:, None].expand(steps, len(grid)), grid.expand(steps, -1))
        pairs = torch.stack([rows[:, :-1], rows[:, 1:] - rows[:, :-1]], dim=-1)
        self.pairs = pairs.reshape(-1, 2).to(dtype=dtype, device=device)
        self.cells = len(grid) - 1
        self.x_low, self.x_high = float(grid[0]), float(grid[-1])
        self.inv_dx = self.cells / (self.x_high - self.x_low)
        beyond = torch.full_like(t, 2.0 * abs(self.x_high) + 1.0)
        self.tail = recommender.action(t, beyond).to(dtype=dtype, device=device)

    @classmethod
    def shared(
        cls, recommender: NominalRecommender, params: ModelParams, dtype: torch.dtype, device
    ) -> RecommenderLookup:
        """The lookup of ``recommender`` on the microstep grid of ``params``, built once per
        process for each grid, dtype and device (every env of a run shares it; read-only)."""
        key = (params.microstep, params.microsteps_per_episode, dtype, torch.device(device))
        built = _LOOKUPS.setdefault(recommender, {})
        if key not in built:
            built[key] = cls(recommender, params, dtype, device)
        return built[key]

    def at(self, microstep: torch.Tensor, count: int) -> _LookupRows:
        """The rows of ``count`` consecutive microsteps from ``microstep[p]`` for each path."""
        steps = microstep[None, :] + torch.arange(count, device=microstep.device)[:, None]
        return _LookupRows(self, steps * self.cells, self.tail[steps])


@dataclass
class _LookupRows:
    lookup: RecommenderLookup
    offsets: torch.Tensor  # [count, n] first flat cell of each path's row
    tails: torch.Tensor  # [count, n] affine-tail action at those times

    def action(self, j: int, x: torch.Tensor) -> torch.Tensor:
        lk = self.lookup
        s = (x - lk.x_low).mul_(lk.inv_dx)
        cell = s.floor().clamp_(0, lk.cells - 1)
        pair = lk.pairs.index_select(0, cell.long().add_(self.offsets[j]))
        inside = torch.addcmul(pair[:, 0], s.sub_(cell), pair[:, 1])
        return torch.where((x >= lk.x_low) & (x <= lk.x_high), inside, self.tails[j])


@dataclass
class IntervalOutcome:
    """What one decision interval produced, per path."""

    reward_components: torch.Tensor  # [n, 8] in the order of REWARD_COMPONENTS
    incident_ages: torch.Tensor  # [n, 2, S] ages at the interval end, 0 where masked
    incident_mask: torch.Tensor  # [n, 2, S] bool
    human_time: torch.Tensor  # int 1{I=0} dt over the interval
    human_effort: torch.Tensor  # int 1{I=0} e dt over the interval
    switches: torch.Tensor  # realised switches in the interval
    intensity: torch.Tensor  # [n, 2] lambda at the interval end (with the committed effort)
    refused: torch.Tensor  # take-overs refused for want of a free supervisor

    @property
    def reward(self) -> torch.Tensor:
        return self.reward_components.sum(-1)


class Simulator:
    """Batched simulator of the turbulent-oversight model (docs/model.md section 2 and 5).

    Args:
        params: the model parameters.
        recommender: the nominal AI recommender ``a*``; built (or loaded from its cache) if None.
        dtype: float32 (default) or float64.
        device: torch device of every tensor.
        max_reported_incidents: padded length of the per-channel incident-age report of one
            interval; a path with more incidents in one interval is flagged invalid.
        microstep: ``"eager"`` (the reference, vectorised over paths, any device and dtype) or
            ``"compiled"`` (the same interval compiled per path with numba, float32 on the
            CPU; equal to rounding, see :mod:`oversight_rl.physics.compiled`).
        network: the agents, supervisors, coupling and per-agent multipliers
            (:class:`~oversight_rl.physics.network.Network`); None is one agent, the
            single-agent model. With ``N`` agents every per-path tensor of the state has
            ``n N`` rows, path-major (row ``p N + i`` is agent ``i`` of path ``p``), and agent
            ``i``'s noise streams are keyed by ``i`` (agent 0's are the single-agent streams).

    Examples:
        >>> sim = Simulator(ModelParams())
        >>> state = sim.initial_state(torch.arange(8), torch.ones(8, dtype=torch.long), seed=0)
        >>> action = torch.tensor([[0.5, 0.5, 0.0]]).expand(8, 3)
        >>> state, outcome = sim.advance(state, action)
        >>> outcome.reward_components.shape
        torch.Size([8, 8])
    """

    def __init__(
        self,
        params: ModelParams,
        recommender: NominalRecommender | None = None,
        dtype: torch.dtype = torch.float32,
        device: torch.device | str = "cpu",
        max_reported_incidents: int = 8,
        microstep: str = "eager",
        network: Network | None = None,
    ) -> None:
        if dtype not in (torch.float32, torch.float64):
            raise ValueError(f"dtype must be torch.float32 or torch.float64, got {dtype}")
        if max_reported_incidents < 1:
            raise ValueError(f"max_reported_incidents must be >= 1, got {max_reported_incidents}")
        self.network = network if network is not None else Network()
        self.agents = self.network.agents
        self.agent_params = self.network.agent_params(params)  # refuses an explosive network
        # one agent runs on its own parameters (the multipliers applied): the single-agent model
        self.params = p = self.agent_params[0] if self.agents == 1 else params
        self.dtype, self.device = dtype, torch.device(device)
        self.recommender = recommender if recommender is not None else NominalRecommender(p)
        if not all(self.recommender.solves(q) for q in self.agent_params):
            raise ValueError(
                "the recommender was solved for other parameters (horizon, dynamics, rewards, "
                "AI cost or QV penalty differ); pass NominalRecommender(params) or None"
            )
        self.max_reported_incidents = int(max_reported_incidents)
        if microstep not in MICROSTEPS:
            raise ValueError(f"microstep={microstep!r} is not supported; allowed: {MICROSTEPS}")
        self.power_law = p.kernel == "power_law"
        self.history_capacity = int(p.history_capacity) if self.power_law else 0
        self.microstep = microstep
        ratio = self.network.branching_ratio(params)
        if ratio >= 1.0:
            warnings.warn(
                f"branching ratio {ratio:.4g} >= 1: the incident process is "
                "explosive; expect paths flagged invalid (thinning bound)",
                RuntimeWarning,
                stacklevel=2,
            )
        self.kernel = fit_kernel(p)
        self.steps_per_decision = p.microsteps_per_decision
        self.steps_per_episode = p.microsteps_per_episode
        self.capacity = int(p.candidate_capacity)
        self.noise = CommonNoise(self.steps_per_episode, capacity=self.capacity, device=self.device)

        def t(v):
            return torch.as_tensor(v, dtype=dtype, device=self.device)

        dt = p.microstep
        active = self.kernel.active
        self.active_rates = t(self.kernel.rates[active])
        self.filter_decay = torch.exp(-self.active_rates * dt)[:, None]  # [filter, 1]: loop
        # layout of the filters is [channel, filter, path]
        self.filter_index = torch.arange(len(active), device=self.device)[None, :]
        self.kernel_weights = t(self.kernel.weights[active])[:, None]
        net = self.network
        self.supervisors = net.supervisors
        self.capacity_binds = net.supervisors < net.agents
        self.coupling = net.coupling if net.coupled else 0.0
        self.adjacency = t(net.adjacency)[None, None]  # G_ij as [1, 1, i, j]
        agents = self.agent_params
        self._shared = _AgentConstants(  # every agent's (identical agents) or agent-major
            baseline=t(np.array([q.baseline for q in agents]).T),  # [2, N]
            excitation_cols=t(np.stack([q.excitation_matrix for q in agents], -1)),  # [2, 2, N]
            human_fixed_cost=t([q.human_fixed_cost_scaled for q in agents]),
            switch_fee=t([q.switch_fee_scaled for q in agents]),
        )
        if net.identical:  # the constants of one agent, broadcast over the rows
            self._shared = _AgentConstants(
                baseline=self._shared.baseline[:, :1],
                excitation_cols=self._shared.excitation_cols[..., :1],
                human_fixed_cost=agents[0].human_fixed_cost_scaled,
                switch_fee=agents[0].switch_fee_scaled,
            )
        self._per_rows: dict[int, _AgentConstants] = {}
        self.ai_keep_effort = t(1.0 - p.ai_effort)
        self.mark_low = t([p.state_mark_low, p.action_mark_low])
        self.mark_width = t(
            [p.state_mark_high - p.state_mark_low, p.action_mark_high - p.action_mark_low]
        )
        # X jumps decay at delta, R at theta0
        self.jump_decay_rate = t([p.delta, p.error_reversion])
        self.x_decay = math.exp(-p.delta * dt)
        self.x_drift_gain = (1.0 - self.x_decay) / p.delta
        self.x_noise_scale = math.sqrt((1.0 - math.exp(-2.0 * p.delta * dt)) / (2.0 * p.delta))
        self.r_decay = math.exp(-p.error_reversion * dt)
        self.r_noise_scale = math.sqrt(
            (1.0 - math.exp(-2.0 * p.error_reversion * dt)) / (2.0 * p.error_reversion)
        )
        ks = torch.arange(self.capacity + 1, dtype=torch.float64)
        self.lookup = RecommenderLookup.shared(self.recommender, p, dtype, self.device)
        self.candidate_cdf = t(poisson.cdf(ks.numpy(), p.incident_thinning_bound * dt))
        self.switch_cdf = t(poisson.cdf(ks.numpy(), p.switch_thinning_bound * dt))
        self._compiled = compiled.CompiledInterval(self) if microstep == "compiled" else None

    def constants(self, rows: int) -> _AgentConstants:
        """The per-agent constants laid out for ``rows`` state rows (broadcast when the agents
        are identical)."""
        shared = self._shared
        if isinstance(shared.switch_fee, float):
            return shared
        if rows not in self._per_rows:
            if rows % self.agents:
                raise ValueError(f"{rows} rows are not a whole number of {self.agents} agents")
            n = rows // self.agents
            self._per_rows[rows] = _AgentConstants(
                baseline=shared.baseline.repeat(1, n),
                excitation_cols=shared.excitation_cols.repeat(1, 1, n),
                human_fixed_cost=shared.human_fixed_cost.repeat(n),
                switch_fee=shared.switch_fee.repeat(n),
            )
        return self._per_rows[rows]

    # ------------------------------------------------------------------ state
    def initial_state(
        self,
        path_ids: torch.Tensor,
        initial_regime: torch.Tensor,
        seed: int,
        episode: torch.Tensor | None = None,
    ) -> SimState:
        """Fresh paths at ``t = 0`` in their initial regimes.

        With ``N`` agents, ``initial_regime`` is ``[n, N]`` (or ``[n N]`` rows) and at most
        ``supervisors`` agents of a path may start Human; ``path_ids`` and ``episode`` stay
        per path ``[n]``."""
        N = self.agents
        if episode is None:
            episode = torch.zeros(path_ids.shape[0], dtype=torch.long, device=self.device)
        initial_regime = initial_regime.reshape(-1)
        if initial_regime.numel() != path_ids.shape[0] * N:
            raise ValueError(
                f"initial_regime has {initial_regime.numel()} entries; allowed: one per agent "
                f"and path ({path_ids.shape[0]} x {N})"
            )
        humans = (initial_regime.view(-1, N) == HUMAN).sum(-1)
        if bool((humans > self.supervisors).any()):
            raise ValueError(
                f"initial_regime puts {int(humans.max())} agents of a path in the Human regime; "
                f"allowed: at most supervisors={self.supervisors}"
            )
        agent = torch.arange(N, device=self.device).repeat(path_ids.shape[0])
        path_ids, episode = path_ids.repeat_interleave(N), episode.repeat_interleave(N)
        p, n = self.params, path_ids.shape[0]
        zeros = torch.zeros(n, dtype=self.dtype, device=self.device)
        x = zeros + p.x0
        r = zeros + p.r0
        return SimState(
            x=x,
            r=r,
            z=torch.zeros(n, 2, len(self.active_rates), dtype=self.dtype, device=self.device),
            recommendation=self.recommendation(torch.zeros_like(path_ids), x) + r,
            regime=initial_regime.long().to(self.device),
            counts=torch.zeros(n, 2, dtype=self.dtype, device=self.device),
            qv=zeros,
            microstep=torch.zeros(n, dtype=torch.long, device=self.device),
            episode=episode,
            key=self.noise.agent_keys(
                self.noise.path_keys(seed, path_ids.to(self.device), episode.to(self.device)),
                agent,
            ),
            invalid=torch.zeros(n, dtype=torch.bool, device=self.device),
            history=torch.full((n, 2, self.history_capacity), -math.inf, dtype=self.dtype,
                               device=self.device),
        )

    def drive(self, z: torch.Tensor) -> torch.Tensor:
        """``sum_l A_kl (H^l + c sum_j G_ij H^{j,l})`` ``[2, n]`` from the active filters in
        loop layout ``[2, K, n]`` (agent ``i`` of each row; the cross term only when coupled)."""
        return self._drive((z * self.kernel_weights).sum(1))

    def _drive(self, excitation: torch.Tensor) -> torch.Tensor:
        """The drive of :meth:`drive` from the excitations ``H^l`` ``[2, n]``.

        Elementwise products and sums over the small dimensions rather than BLAS products,
        whose rounding can depend on the batch size: a path's numbers must not depend on its
        neighbours.
        """
        if self.coupling:
            own = excitation.view(2, -1, 1, self.agents)  # [l, path, 1, j]
            cross = (own * self.adjacency).sum(-1).view(2, -1)  # sum_j G_ij H^{j,l}
            excitation = excitation + self.coupling * cross
        return (excitation * self.constants(excitation.shape[-1]).excitation_cols).sum(1)

    def _phi(self, age: torch.Tensor) -> torch.Tensor:
        """The power-law kernel ``(1 + rho r)^(-beta)`` at the ages ``r`` (0 at ``r = inf``)."""
        p = self.params
        return (age * p.kernel_rho).add_(1.0).pow_(-p.kernel_beta)

    def _stored_excitation(self, state: SimState) -> _StoredExcitation:
        """The power law's ``H^j`` of the stored incidents at the starts of the interval's
        microsteps and at its end (one pass over the paths' incidents, not their padding)."""
        J, n = self.steps_per_decision, state.x.shape[0]
        steps = torch.arange(J + 1, device=self.device)[:, None]
        now = (state.microstep[None, :] + steps).to(self.dtype) * self.params.microstep
        path, channel, slot = (state.history > -math.inf).nonzero(as_tuple=True)
        gain = self._phi(now[:, path] - state.history[path, channel, slot])  # [J + 1, stored]
        h = torch.zeros(J + 1, 2 * n, dtype=self.dtype, device=self.device)
        return _StoredExcitation(now, h.index_add_(1, channel * n + path, gain).view(J + 1, 2, n))

    def _exact_excitation(
        self, stored: _StoredExcitation, j: int, cand: _Candidates, recent: torch.Tensor
    ) -> torch.Tensor:
        """The power law's ``H^j`` ``[2, n]`` at the start of microstep ``j`` (``J``: the
        interval's end): the stored incidents' and those of the interval's accepted candidates
        ``recent`` (indices into ``cand``)."""
        h = stored.h[j]
        if recent.numel() == 0:
            return h
        now = stored.now[j].index_select(0, cand.path[recent])
        gain = self._phi(now - cand.time[recent])
        return h.reshape(-1).index_put((cand.cell[recent],), gain, accumulate=True).view_as(h)

    def intensity(self, z: torch.Tensor, effort: torch.Tensor) -> torch.Tensor:
        """``lambda^k = mu_k + (1 - e_bar) * drive`` ``[n, 2]`` for the filters ``z``
        ``[n, 2, K]`` and the effective effort ``e_bar`` (see :meth:`drive`)."""
        drive = self.drive(z.permute(1, 2, 0))
        baseline = self.constants(z.shape[0]).baseline
        return torch.addcmul(baseline, 1.0 - effort, drive).T

    def effective_effort(self, regime: torch.Tensor, effort: torch.Tensor) -> torch.Tensor:
        return torch.where(regime == HUMAN, effort, self.params.ai_effort)

    def recommendation(self, microstep: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        """``a*(t, x)`` at the paths' microstep times (without the error ``R``)."""
        return self.lookup.at(microstep, 1).action(0, x)

    # ------------------------------------------------------------------ one interval
    def advance(
        self, state: SimState, action: torch.Tensor
    ) -> tuple[SimState, IntervalOutcome]:
        """Advance every path by one decision interval under the committed ``(a, e, nu)``.

        Args:
            state: the paths at a decision epoch (none may be at the horizon).
            action: ``[n, 3]`` physical controls inside their boxes.

        Returns:
            The state at the next decision epoch and what happened during the interval.
        """
        a, e, nu = action[:, 0], action[:, 1], action[:, 2]
        interval = self._compiled if self._compiled is not None else self._interval_eager
        steps = interval(state, a, e, nu)
        new_state = SimState(
            x=steps.x,
            r=steps.r,
            z=steps.z,
            recommendation=steps.recommendation,
            regime=torch.where(steps.human > 0.5, HUMAN, AI),
            counts=steps.counts,
            qv=state.qv + steps.diffusion_qv + steps.jump_qv,
            microstep=state.microstep + self.steps_per_decision,
            episode=state.episode,
            key=state.key,
            invalid=state.invalid | steps.invalid,
            history=steps.history,
        )
        outcome = IntervalOutcome(
            reward_components=steps.reward_components,
            incident_ages=steps.incident_ages,
            incident_mask=steps.incident_mask,
            human_time=steps.human_time,
            human_effort=steps.human_time * e,
            switches=steps.switches,
            intensity=steps.intensity,
            refused=torch.zeros_like(steps.switches) if steps.refused is None else steps.refused,
        )
        return new_state, outcome

    def _interval_eager(
        self, state: SimState, a: torch.Tensor, e: torch.Tensor, nu: torch.Tensor
    ) -> IntervalSteps:
        """The reference implementation of an interval: the draws and the candidates
        vectorised over paths, then one vectorised pass per microstep."""
        p, n = self.params, a.shape[0]
        noise = self.noise_draws(state, nu)
        cand = self._candidates(state, noise)
        lookup = self.lookup.at(state.microstep + 1, self.steps_per_decision)
        stored = self._stored_excitation(state) if self.power_law else None
        steps = self._microsteps_eager(state, a, e, noise, cand, lookup, stored)
        hits = steps.hits
        counts = state.counts.index_put(
            (cand.path[hits], cand.channel[hits]), torch.ones_like(cand.age[hits]), accumulate=True
        )
        mark = cand.mark[hits]
        jump_qv = torch.zeros_like(steps.x).index_put_(
            (cand.path[hits],), torch.where(cand.channel[hits] == 0, mark * mark, 0.0),
            accumulate=True,
        )
        ages, mask, overflow = self._report(cand, hits, n)
        history, forgot = self._remember(state, cand, hits)
        broke_bound = (steps.lam_max > p.incident_thinning_bound).any(0)
        J, dt, x = self.steps_per_decision, p.microstep, steps.x
        humans, a_hats = steps.humans, steps.a_hats
        diffusion_qv = steps.variances.sum(0) * dt
        human_time = humans.sum(0) * dt
        switches = steps.flips.sum(0).to(self.dtype)
        const = self.constants(n)
        terminal = state.microstep + J >= self.steps_per_episode
        eta_half = 0.5 * p.qv_penalty
        components = torch.stack(
            [
                p.running_reward(steps.xs).sum(0) * dt,
                torch.where(terminal, p.terminal_reward(x), torch.zeros_like(x)),
                -(const.human_fixed_cost + p.human_action_cost * a * a
                  + p.human_effort_cost * e * e) * human_time,
                -((1.0 - humans) * (p.ai_fixed_cost + a_hats * a_hats)).sum(0) * dt,
                -(0.5 * p.switch_rate_cost) * nu * nu * (J * dt),
                -const.switch_fee * switches,
                -eta_half * diffusion_qv,
                -eta_half * jump_qv,
            ],
            dim=-1,
        )
        effort = self.effective_effort(torch.where(steps.human > 0.5, HUMAN, AI), e)
        if self.power_law:
            drive = self._drive(self._exact_excitation(stored, J, cand, hits))
            intensity = torch.addcmul(const.baseline, 1.0 - effort, drive).T
        else:
            intensity = self.intensity(steps.z, effort)
        return IntervalSteps(
            **{f.name: getattr(steps, f.name) for f in fields(_IntervalEnd)},
            reward_components=components,
            human_time=human_time,
            diffusion_qv=diffusion_qv,
            counts=counts,
            jump_qv=jump_qv,
            switches=switches,
            intensity=intensity,
            incident_ages=ages,
            incident_mask=mask,
            invalid=noise.overflow | broke_bound | overflow | forgot,
            history=history,
            refused=steps.refused,
        )

    def _microsteps_eager(
        self,
        state: SimState,
        a: torch.Tensor,
        e: torch.Tensor,
        noise: _IntervalNoise,
        cand: _Candidates,
        lookup: _LookupRows,
        stored: _StoredExcitation | None,
    ) -> _MicrostepResult:
        """The reference loop: one vectorised pass over the paths per microstep (``stored``:
        the power law's excitation of the stored incidents, None for the mixture)."""
        p, J, n = self.params, self.steps_per_decision, a.shape[0]
        keep_effort = 1.0 - e  # 1 - e_bar in Human mode; 1 - eps in AI mode
        human_drift = a * self.x_drift_gain
        x, r, recommendation = state.x, state.r, state.recommendation
        z = state.z.permute(1, 2, 0).contiguous()  # loop layout [channel, filter, path]
        human = (state.regime == HUMAN).to(self.dtype)
        baseline = self.constants(n).baseline
        humans, a_hats, variances, xs, lam_max, accepted = [], [], [], [], None, []
        flips, refused = [], torch.zeros(n, dtype=self.dtype, device=self.device)
        for j in range(J):
            a_hat = recommendation.clamp(0.0, p.action_max)
            alpha_drift = torch.lerp(a_hat * self.x_drift_gain, human_drift, human)
            sigma = torch.lerp(a_hat, a, human).mul_(p.sigma1).add_(p.sigma0)
            keep = torch.lerp(self.ai_keep_effort, keep_effort, human)
            if stored is None:
                drive = self.drive(z)
            else:
                recent = torch.cat(accepted) if accepted else cand.path[:0]
                drive = self._drive(self._exact_excitation(stored, j, cand, recent))
            lam = torch.addcmul(baseline, keep, drive)  # [2, n]
            lam_max = lam if lam_max is None else torch.maximum(lam_max, lam)
            big_l = lam[0] + lam[1]
            gamma = (big_l / (big_l + 1.0)).mul_(p.gamma1).add_(p.gamma0)
            error_vol = (big_l / (big_l + p.error_vol_half)).mul_(p.error_vol_gain)
            error_vol.add_(p.error_vol_base)
            variance = torch.addcmul(sigma * sigma, gamma, gamma)
            humans.append(human)
            a_hats.append(a_hat)
            variances.append(variance)
            xs.append(x)

            y = torch.empty(2, n, dtype=self.dtype, device=self.device)  # (X, R) at the end
            torch.addcmul(alpha_drift, variance.sqrt(), noise.w_x[j], out=y[0])
            y[0].add_(x, alpha=self.x_decay)
            torch.addcmul(r * self.r_decay, error_vol, noise.w_r[j], out=y[1])
            z = z * self.filter_decay
            hit = cand.accepted_in(j, lam)
            if hit is not None:
                y.view(-1).index_put_((cand.cell[hit],), cand.jump[hit], accumulate=True)
                gain = torch.exp(-cand.age[hit][:, None] * self.active_rates)
                z.index_put_(
                    (cand.channel[hit][:, None], self.filter_index, cand.path[hit][:, None]),
                    gain,
                    accumulate=True,
                )
                accepted.append(hit)
            x, r = y[0], y[1]
            flip = noise.flips[j]
            if self.capacity_binds:
                flip, refusals = self.capacity_rule(flip, human)
                refused = refused + refusals
            flips.append(flip)
            human = torch.where(flip, 1.0 - human, human)
            recommendation = lookup.action(j, x).add_(r)
        return _MicrostepResult(
            x=x,
            r=r,
            z=z.permute(2, 0, 1),
            recommendation=recommendation,
            human=human,
            humans=torch.stack(humans),
            a_hats=torch.stack(a_hats),
            variances=torch.stack(variances),
            xs=torch.stack(xs),
            lam_max=lam_max,
            hits=torch.cat(accepted) if accepted else cand.path[:0],
            flips=torch.stack(flips),
            refused=refused if self.capacity_binds else None,
        )

    def capacity_rule(
        self, flips: torch.Tensor, human: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The capacity rule at a microstep's end: the realised flips ``[n]`` and the refused
        take-overs ``[n]`` (float) of the accepted switch candidates ``flips``.

        Hand-backs (Human -> AI) are never refused and free their supervisors first; then the
        take-overs (AI -> Human) are granted in agent order while a supervisor is free. A
        refused take-over flips nothing (and so costs no fee)."""
        flips, is_human = flips.view(-1, self.agents), human.view(-1, self.agents) > 0.5
        hand_back, take_over = flips & is_human, flips & ~is_human
        free = self.supervisors - (is_human & ~hand_back).sum(-1, keepdim=True)
        granted = take_over & (take_over.cumsum(-1) <= free)
        refused = (take_over & ~granted).view(-1).to(self.dtype)
        return (hand_back | granted).view(-1), refused

    # ------------------------------------------------------------------ noise of an interval
    def noise_draws(self, state: SimState, nu: torch.Tensor) -> _IntervalNoise:
        """All per-microstep draws of the interval at once (they do not depend on the state),
        each ``[J, n, ...]``."""
        J = self.steps_per_decision
        u = hash_to_uniform(self.noise.microstep_hashes(state.key, state.microstep, J), self.dtype)
        w_x, w_r = box_muller(u[..., 0], u[..., 1])
        candidate_u = u[..., 2:4].contiguous()  # inverse-CDF Poisson counts, resolved later
        # switch candidates: Poisson counts by inverse CDF, resolved only where non-zero; an
        # accepted switch <=> the least acceptance uniform of the n candidates is below
        # x = nu / nu_bar, which for one uniform v happens exactly when v > (1 - x)^n
        n = nu.shape[0]
        cells = (u[..., 4] > self.switch_cdf[0]).view(-1).nonzero().squeeze(1)
        counts = torch.searchsorted(self.switch_cdf, u[..., 4].reshape(-1)[cells])
        path = cells % n
        keep = (1.0 - nu / self.params.switch_thinning_bound).index_select(0, path) ** counts
        flips = torch.zeros(u.shape[:2], dtype=torch.bool, device=self.device)
        flips.view(-1)[cells] = u[..., 5].reshape(-1)[cells] > keep
        overflow = torch.zeros(n, dtype=torch.bool, device=self.device)
        overflow[path[counts > self.capacity]] = True
        return _IntervalNoise(
            w_x=w_x.mul_(self.x_noise_scale),
            w_r=w_r.mul_(self.r_noise_scale * self.params.error_vol_scale),
            candidate_u=candidate_u,
            flips=flips,
            overflow=overflow,
        )

    def _candidates(self, state: SimState, noise: _IntervalNoise) -> _Candidates:
        """The interval's incident candidates with everything an acceptance needs.

        Most (microstep, path, channel) cells draw no candidate; only the occupied ones are
        resolved (count by inverse CDF, then one entry per candidate slot).
        """
        J, dt, cap = self.steps_per_decision, self.params.microstep, self.capacity
        n = state.x.shape[0]
        j, path, channel = (noise.candidate_u > self.candidate_cdf[0]).nonzero(as_tuple=True)
        counts = torch.searchsorted(self.candidate_cdf, noise.candidate_u[j, path, channel])
        overflow = torch.zeros(n, dtype=torch.bool, device=self.device)
        overflow[path[counts > cap]] = True
        slot = torch.zeros_like(j)
        if bool((counts > 1).any()):  # rare: several candidates in one cell
            counts = counts.clamp_(max=cap)
            source = torch.repeat_interleave(counts)
            cell_start = counts.cumsum(0) - counts
            slot = torch.arange(len(source), device=self.device) - cell_start[source]
            j, path, channel = j[source], path[source], channel[source]
        microstep = state.microstep.index_select(0, path) + j
        row = (microstep * 2 + channel) * cap + slot
        h = self.noise.candidate_hashes(state.key.index_select(0, path), row)
        u = hash_to_uniform(h, self.dtype)
        age = (1.0 - u[:, 0]) * dt  # to the end of the candidate's microstep
        time = (microstep + 1).to(self.dtype) * dt - age  # in the episode
        mark = torch.addcmul(self.mark_low.index_select(0, channel),
                             self.mark_width.index_select(0, channel), u[:, 2])
        per_step = torch.bincount(j, minlength=J).cumsum(0).tolist()
        return _Candidates(
            path=path,
            channel=channel,
            microstep_in_interval=j,
            cell=channel * n + path,
            threshold=u[:, 1] * self.params.incident_thinning_bound,
            age=age,
            time=time,
            mark=mark,
            jump=-mark * torch.exp(-self.jump_decay_rate.index_select(0, channel) * age),
            bounds=[0, *per_step],
            overflow=overflow,
        )

    def _report(
        self, cand: _Candidates, hits: torch.Tensor, n: int
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Padded per-channel ages of the interval's incidents and the overflow flags (report
        capacity and candidate capacity)."""
        size = self.max_reported_incidents
        ages = torch.zeros(n, 2, size, dtype=self.dtype, device=self.device)
        mask = torch.zeros(n, 2, size, dtype=torch.bool, device=self.device)
        overflow = cand.overflow.clone()
        if hits.numel() == 0:
            return ages, mask, overflow
        path, channel = cand.path[hits], cand.channel[hits]
        remaining = (self.steps_per_decision - 1 - cand.microstep_in_interval[hits]).to(self.dtype)
        age = cand.age[hits] + remaining * self.params.microstep  # to the interval's end
        order, rank = _ranks(path * 2 + channel)
        path, channel, age = path[order], channel[order], age[order]
        fits = rank < size
        overflow[path[~fits]] = True
        idx = (path[fits], channel[fits], rank[fits])
        ages[idx] = age[fits]
        mask[idx] = True
        return ages, mask, overflow

    def _remember(
        self, state: SimState, cand: _Candidates, hits: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The paths' incident histories with the interval's incidents appended (power law; the
        mixture keeps none) and the paths whose history overflowed its capacity."""
        overflow = torch.zeros_like(state.invalid)
        if not self.power_law or hits.numel() == 0:
            return state.history, overflow
        path, channel = cand.path[hits], cand.channel[hits]
        order, rank = _ranks(path * 2 + channel)
        path, channel, time = path[order], channel[order], cand.time[hits][order]
        slot = state.counts[path, channel].long() + rank  # the counts before the interval
        fits = slot < self.history_capacity
        overflow[path[~fits]] = True
        history = state.history.index_put((path[fits], channel[fits], slot[fits]), time[fits])
        return history, overflow


def _ranks(group: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The stable order that sorts ``group`` and each sorted entry's rank among its equals."""
    group, order = torch.sort(group, stable=True)
    return order, torch.arange(len(group), device=group.device) - torch.searchsorted(group, group)


@dataclass
class _MicrostepResult(_IntervalEnd):
    """What the eager microstep loop hands back to :meth:`Simulator._interval_eager`."""

    humans: torch.Tensor  # [J, n] 1.0 in Human mode during each microstep
    a_hats: torch.Tensor  # [J, n] clipped AI action of each microstep
    variances: torch.Tensor  # [J, n] diffusion variance of X of each microstep
    xs: torch.Tensor  # [J, n] X at the start of each microstep
    lam_max: torch.Tensor  # [2, n] largest intensity over the microsteps
    hits: torch.Tensor  # indices of the accepted candidates, in microstep order
    flips: torch.Tensor  # [J, n] realised regime flips at the microstep ends
    refused: torch.Tensor | None  # [n] refused take-overs (None: the capacity never binds)


@dataclass
class _StoredExcitation:
    """The power law's excitation of the incidents stored before an interval."""

    now: torch.Tensor  # [J + 1, n] the times of the microstep starts and of the interval's end
    h: torch.Tensor  # [J + 1, 2, n] H^j of the stored incidents at those times


@dataclass
class _AgentConstants:
    """The constants that the per-agent multipliers change, laid out for the state rows (or
    broadcast over them when the agents are identical)."""

    baseline: torch.Tensor  # [2, rows or 1] mu
    excitation_cols: torch.Tensor  # [2, 2, rows or 1] A_kl
    human_fixed_cost: torch.Tensor | float  # [rows] or one value: s_c k0
    switch_fee: torch.Tensor | float  # [rows] or one value: s_K chi


@dataclass
class _IntervalNoise:
    w_x: torch.Tensor  # [J, n] scaled normal of the X step
    w_r: torch.Tensor  # [J, n] scaled normal of the R step
    candidate_u: torch.Tensor  # [J, n, 2] candidate-count uniforms
    flips: torch.Tensor  # [J, n] regime flips at the microstep ends
    overflow: torch.Tensor  # [n] more switch candidates than the capacity


@dataclass
class _Candidates:
    """The interval's incident candidates, ordered by microstep (slices in ``bounds``)."""

    path: torch.Tensor
    channel: torch.Tensor
    microstep_in_interval: torch.Tensor
    cell: torch.Tensor  # flat index of (channel, path) in [2, n]: lambda, and the (X, R) pair
    threshold: torch.Tensor  # accepted when lambda exceeds this (acceptance uniform x bound)
    age: torch.Tensor  # to the end of the candidate's microstep
    time: torch.Tensor  # in the episode: the end of its microstep less the age
    mark: torch.Tensor  # M^S (state) or M^A (action)
    jump: torch.Tensor  # -M e^{-rate age}: the change of X (state) or R (action) at the end
    bounds: list[int]
    overflow: torch.Tensor  # [n] a cell drew more candidates than the capacity

    def accepted_in(self, j: int, lam: torch.Tensor) -> torch.Tensor | None:
        """Indices of the accepted candidates of microstep ``j`` (thinning), or None."""
        lo, hi = self.bounds[j], self.bounds[j + 1]
        if lo == hi:
            return None
        keep = (self.threshold[lo:hi] < lam.view(-1)[self.cell[lo:hi]]).nonzero()
        return keep.squeeze(1).add_(lo) if keep.numel() else None
