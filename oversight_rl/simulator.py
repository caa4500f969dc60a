"""The microstep protocol of spec section 5, in plain tensors.

:class:`Simulator` advances a batch of paths over one decision interval: frozen coefficients per
microstep, exact exponential (OU) integration of ``X``, ``R`` and the filters, thinning of the
incident candidates with age-decayed jump effects at the microstep end, relaxed switching at the
microstep end, quadratic-variation accounting and the interval reward with its eight components.
No TensorDict is built here; :class:`~oversight_rl.envs.TurbulentOversightEnv` wraps it.

Internally the simulator carries only the *active* filters (non-zero kernel weight): the others
never change an intensity. The public 40-filter bank is rebuilt by the
:class:`~oversight_rl.transforms.HawkesFilterBank` transform from the reported incident ages.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import torch
from scipy.stats import poisson

from oversight_rl.kernel import fit_kernel
from oversight_rl.noise import CommonNoise, box_muller, hash_to_uniform
from oversight_rl.params import REWARD_COMPONENTS, ModelParams
from oversight_rl.recommender import NominalRecommender

HUMAN, AI = 0, 1


@dataclass
class SimState:
    """Per-path state of a batch of paths (every tensor has the batch as first dimension).

    Tensors are replaced, never modified in place, so that a tensor handed out in an
    observation keeps its value.
    """

    x: torch.Tensor  # project quality X
    r: torch.Tensor  # recommendation error R
    z: torch.Tensor  # active filters Z^{k,j}, [n, 2, K_active]
    excitation: torch.Tensor  # H^j = sum_k w_k Z^{k,j}, [n, 2]
    recommendation: torch.Tensor  # raw AI recommendation a*(t, X) + R
    regime: torch.Tensor  # 0 Human, 1 AI (long)
    counts: torch.Tensor  # incident counts N^S, N^A, [n, 2]
    qv: torch.Tensor  # realised quadratic variation [X]_t
    microstep: torch.Tensor  # microsteps elapsed in the episode (long)
    episode: torch.Tensor  # episodes started by this path since the seed was set (long)
    key: torch.Tensor  # noise key of (seed, path id, episode)
    invalid: torch.Tensor  # path broke the thinning bound or a candidate capacity (bool)

    def where(self, mask: torch.Tensor, other: SimState) -> SimState:
        """A state with ``other``'s rows where ``mask`` and this state's rows elsewhere."""
        merged = {}
        for f in fields(self):
            mine, theirs = getattr(self, f.name), getattr(other, f.name)
            m = mask.view(-1, *([1] * (mine.dim() - 1)))
            merged[f.name] = torch.where(m, theirs, mine)
        return SimState(**merged)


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

    @property
    def reward(self) -> torch.Tensor:
        return self.reward_components.sum(-1)


class Simulator:
    """Batched simulator of the turbulent-oversight model (spec sections 2 and 5).

    Args:
        params: the model parameters.
        recommender: the nominal AI recommender ``a*``; built (or loaded from its cache) if None.
        dtype: float32 (default) or float64.
        device: torch device of every tensor.
        max_reported_incidents: padded length of the per-channel incident-age report of one
            interval; a path with more incidents in one interval is flagged invalid.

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
    ) -> None:
        if dtype not in (torch.float32, torch.float64):
            raise ValueError(f"dtype must be torch.float32 or torch.float64, got {dtype}")
        if max_reported_incidents < 1:
            raise ValueError(f"max_reported_incidents must be >= 1, got {max_reported_incidents}")
        self.params = p = params
        self.dtype, self.device = dtype, torch.device(device)
        self.recommender = recommender if recommender is not None else NominalRecommender(p)
        self.max_reported_incidents = int(max_reported_incidents)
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
        self.active_weights = t(self.kernel.weights[active])
        self.filter_decay = torch.exp(-self.active_rates * dt)
        self.baseline = t(p.baseline)
        self.ai_effort = t(p.ai_effort)
        self.excitation_t = t(p.excitation_matrix.T)  # H @ A^T gives sum_j A_ij H^j
        self.mark_low = t([p.state_mark_low, p.action_mark_low])
        self.mark_width = t(
            [p.state_mark_high - p.state_mark_low, p.action_mark_high - p.action_mark_low]
        )
        self.jump_decay_rate = t([p.delta, p.error_reversion])  # X jumps decay at delta, R at theta0
        self.x_decay = math.exp(-p.delta * dt)
        self.x_drift_gain = (1.0 - self.x_decay) / p.delta
        self.x_noise_scale = math.sqrt((1.0 - math.exp(-2.0 * p.delta * dt)) / (2.0 * p.delta))
        self.r_decay = math.exp(-p.error_reversion * dt)
        self.r_noise_scale = math.sqrt(
            (1.0 - math.exp(-2.0 * p.error_reversion * dt)) / (2.0 * p.error_reversion)
        )
        ks = torch.arange(self.capacity + 1, dtype=torch.float64)
        self.candidate_cdf = t(poisson.cdf(ks.numpy(), p.incident_thinning_bound * dt))
        self.switch_cdf = t(poisson.cdf(ks.numpy(), p.switch_thinning_bound * dt))

    # ------------------------------------------------------------------ state
    def initial_state(
        self,
        path_ids: torch.Tensor,
        initial_regime: torch.Tensor,
        seed: int,
        episode: torch.Tensor | None = None,
    ) -> SimState:
        """Fresh paths at ``t = 0`` in their initial regimes."""
        p, n = self.params, path_ids.shape[0]
        if episode is None:
            episode = torch.zeros(n, dtype=torch.long, device=self.device)
        zeros = torch.zeros(n, dtype=self.dtype, device=self.device)
        x = zeros + p.x0
        r = zeros + p.r0
        return SimState(
            x=x,
            r=r,
            z=torch.zeros(n, 2, len(self.active_rates), dtype=self.dtype, device=self.device),
            excitation=torch.zeros(n, 2, dtype=self.dtype, device=self.device),
            recommendation=self.recommender.action(zeros, x) + r,
            regime=initial_regime.long().to(self.device),
            counts=torch.zeros(n, 2, dtype=self.dtype, device=self.device),
            qv=zeros,
            microstep=torch.zeros(n, dtype=torch.long, device=self.device),
            episode=episode,
            key=self.noise.path_keys(seed, path_ids.to(self.device), episode),
            invalid=torch.zeros(n, dtype=torch.bool, device=self.device),
        )

    def intensity(self, excitation: torch.Tensor, effort: torch.Tensor) -> torch.Tensor:
        """``lambda^i = mu_i + (1 - e_bar) sum_j A_ij H^j`` for effective effort ``e_bar``."""
        return self.baseline + (1.0 - effort)[:, None] * (excitation @ self.excitation_t)

    def effective_effort(self, regime: torch.Tensor, effort: torch.Tensor) -> torch.Tensor:
        return torch.where(regime == HUMAN, effort, self.params.ai_effort)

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
        p, J, dt = self.params, self.steps_per_decision, self.params.microstep
        n = action.shape[0]
        a, e, nu = action[:, 0], action[:, 1], action[:, 2]
        noise = self.noise_draws(state, nu)
        cand = self._candidates(state, noise.candidate_counts)

        x, r, z, regime = state.x, state.r, state.z, state.regime
        excitation, recommendation = state.excitation, state.recommendation
        counts, invalid = state.counts.clone(), state.invalid | noise.overflow
        human_steps = torch.zeros_like(x)
        running = torch.zeros_like(x)
        ai_cost = torch.zeros_like(x)
        diffusion_qv = torch.zeros_like(x)
        jump_qv = torch.zeros_like(x)
        accepted = []
        for j in range(J):
            human = (regime == HUMAN).to(self.dtype)
            a_hat = recommendation.clamp(0.0, p.action_max)
            alpha = torch.lerp(a_hat, a, human)
            lam = self.intensity(excitation, torch.lerp(self.ai_effort, e, human))
            invalid = invalid | (lam > p.incident_thinning_bound).any(-1)
            big_l = lam.sum(-1)
            sigma = p.sigma0 + p.sigma1 * alpha
            gamma = p.gamma0 + p.gamma1 * big_l / (1.0 + big_l)
            error_vol = p.error_vol_scale * (
                p.error_vol_base + p.error_vol_gain * big_l / (p.error_vol_half + big_l)
            )
            running = running + p.running_reward(x)
            ai_cost = ai_cost + (1.0 - human) * (p.ai_fixed_cost + a_hat * a_hat)
            variance = sigma * sigma + gamma * gamma
            diffusion_qv = diffusion_qv + variance
            human_steps = human_steps + human

            x = (
                x * self.x_decay
                + alpha * self.x_drift_gain
                + self.x_noise_scale * variance.sqrt() * noise.w_x[:, j]
            )
            r = r * self.r_decay + (self.r_noise_scale * error_vol) * noise.w_r[:, j]
            z = z * self.filter_decay
            hit = cand.in_microstep(j, lam, p.incident_thinning_bound)
            if hit is not None:
                path, channel, age, mark = hit
                jumps = torch.zeros(n, 2, dtype=self.dtype, device=self.device)
                jumps.index_put_(
                    (path, channel), mark * torch.exp(-self.jump_decay_rate[channel] * age),
                    accumulate=True,
                )
                x, r = x - jumps[:, 0], r - jumps[:, 1]
                z = z.index_put(
                    (path, channel), torch.exp(-age[:, None] * self.active_rates), accumulate=True
                )
                counts.index_put_((path, channel), torch.ones_like(age), accumulate=True)
                state_hit = channel == 0
                jump_qv.index_put_(
                    (path[state_hit],), mark[state_hit] ** 2, accumulate=True
                )
                accepted.append((path, channel, age + (J - 1 - j) * dt))
            regime = torch.where(noise.flips[:, j], 1 - regime, regime)
            excitation = z @ self.active_weights
            t_next = (state.microstep + j + 1).to(self.dtype) * dt
            recommendation = self.recommender.action(t_next, x) + r

        microstep = state.microstep + J
        human_time = human_steps * dt
        switches = noise.flips.sum(-1).to(self.dtype)
        terminal = microstep >= self.steps_per_episode
        eta_half = 0.5 * p.qv_penalty
        components = torch.stack(
            [
                running * dt,
                torch.where(terminal, p.terminal_reward(x), torch.zeros_like(x)),
                -(p.human_fixed_cost_scaled + p.human_action_cost * a * a
                  + p.human_effort_cost * e * e) * human_time,
                -ai_cost * dt,
                -(0.5 * p.switch_rate_cost) * nu * nu * (J * dt),
                -p.switch_fee_scaled * switches,
                -eta_half * diffusion_qv * dt,
                -eta_half * jump_qv,
            ],
            dim=-1,
        )
        ages, mask, overflow = self._report(accepted, n)
        new_state = SimState(
            x=x,
            r=r,
            z=z,
            excitation=excitation,
            recommendation=recommendation,
            regime=regime,
            counts=counts,
            qv=state.qv + diffusion_qv * dt + jump_qv,
            microstep=microstep,
            episode=state.episode,
            key=state.key,
            invalid=invalid | overflow,
        )
        outcome = IntervalOutcome(
            reward_components=components,
            incident_ages=ages,
            incident_mask=mask,
            human_time=human_time,
            human_effort=human_time * e,
            switches=switches,
            intensity=self.intensity(excitation, self.effective_effort(regime, e)),
        )
        return new_state, outcome

    # ------------------------------------------------------------------ noise of an interval
    def noise_draws(self, state: SimState, nu: torch.Tensor) -> _IntervalNoise:
        """All per-microstep draws of the interval at once (they do not depend on the state)."""
        J = self.steps_per_decision
        u = hash_to_uniform(self.noise.microstep_uniforms(state.key, state.microstep, J), self.dtype)
        w_x, w_r = box_muller(u[..., 0], u[..., 1])
        # inverse-CDF Poisson counts: the number of CDF values below the uniform
        candidate_counts = torch.searchsorted(self.candidate_cdf, u[..., 2:4].contiguous())
        switch_counts = torch.searchsorted(self.switch_cdf, u[..., 4].contiguous())
        overflow = (candidate_counts > self.capacity).flatten(1).any(-1) | (
            switch_counts > self.capacity
        ).any(-1)
        # accepted switch <=> min of the candidates' acceptance uniforms < nu / nu_bar; with
        # n candidates that min is below x exactly when v > (1 - x)^n for one uniform v
        keep = (1.0 - nu / self.params.switch_thinning_bound)[:, None] ** switch_counts
        flips = u[..., 5] > keep
        return _IntervalNoise(w_x, w_r, candidate_counts, flips, overflow)

    def _candidates(self, state: SimState, counts: torch.Tensor) -> _Candidates:
        J, dt = self.steps_per_decision, self.params.microstep
        slots = torch.arange(self.capacity, device=self.device)
        present = slots < counts.clamp(max=self.capacity)[..., None]  # [n, J, 2, cap]
        j, path, channel, slot = present.permute(1, 0, 2, 3).nonzero(as_tuple=True)
        u = hash_to_uniform(
            self.noise.candidate_uniforms(
                state.key[path], state.microstep[path] + j, channel, slot
            ),
            self.dtype,
        )
        per_step = torch.bincount(j, minlength=J).tolist()
        return _Candidates(
            path=path,
            channel=channel,
            age=(1.0 - u[:, 0]) * dt,
            accept=u[:, 1],
            mark=self.mark_low[channel] + self.mark_width[channel] * u[:, 2],
            bounds=[0, *torch.tensor(per_step).cumsum(0).tolist()],
        )

    def _report(
        self, accepted: list[tuple[torch.Tensor, ...]], n: int
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Padded per-channel ages of the interval's incidents and the report overflow flag."""
        size = self.max_reported_incidents
        ages = torch.zeros(n, 2, size, dtype=self.dtype, device=self.device)
        mask = torch.zeros(n, 2, size, dtype=torch.bool, device=self.device)
        overflow = torch.zeros(n, dtype=torch.bool, device=self.device)
        if not accepted:
            return ages, mask, overflow
        path, channel, age = (torch.cat(parts) for parts in zip(*accepted))
        group = path * 2 + channel
        group, order = torch.sort(group, stable=True)
        rank = torch.arange(len(group), device=self.device) - torch.searchsorted(group, group)
        path, channel, age = path[order], channel[order], age[order]
        fits = rank < size
        overflow[path[~fits]] = True
        idx = (path[fits], channel[fits], rank[fits])
        ages[idx] = age[fits]
        mask[idx] = True
        return ages, mask, overflow


@dataclass
class _IntervalNoise:
    w_x: torch.Tensor
    w_r: torch.Tensor
    candidate_counts: torch.Tensor
    flips: torch.Tensor
    overflow: torch.Tensor


@dataclass
class _Candidates:
    """The interval's incident candidates, ordered by microstep (slices in ``bounds``)."""

    path: torch.Tensor
    channel: torch.Tensor
    age: torch.Tensor  # to the end of the candidate's microstep
    accept: torch.Tensor
    mark: torch.Tensor
    bounds: list[int]

    def in_microstep(self, j: int, lam: torch.Tensor, bound: float):
        """The accepted candidates of microstep ``j`` as (path, channel, age, mark), or None."""
        lo, hi = self.bounds[j], self.bounds[j + 1]
        if lo == hi:
            return None
        path, channel = self.path[lo:hi], self.channel[lo:hi]
        keep = (self.accept[lo:hi] * bound < lam[path, channel]).nonzero().squeeze(1)
        if keep.numel() == 0:
            return None
        keep = keep + lo
        return self.path[keep], self.channel[keep], self.age[keep], self.mark[keep]
