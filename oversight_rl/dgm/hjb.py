"""HJB residuals of the full-information benchmarks (docs/model.md section 6), term by term.

Two systems share one Hamiltonian:

* :class:`PureHumanHJB`, the fixed-Human problem on ``(t, x, z)``: one value ``W``, controls
  ``(a, e)``, no switching, no recommendation error (the human does not observe ``R``);
* :class:`OracleHJB`, the coupled two-regime oracle on ``(t, x, z, zeta)``: values ``V_0``
  (Human) and ``V_1`` (AI), switching intensity ``nu`` in both regimes.

For regime ``i`` with effective action ``alpha`` and effort ``e_bar`` (``alpha = a``,
``e_bar = e`` in Human mode; ``alpha = a_hat = clip(a*(t, x) + zeta, 0, 1)``, ``e_bar = eps``
in AI mode), :meth:`BenchmarkHJB.hamiltonian_terms` returns the named terms whose sum is the
residual ``0 = V_t + H``::

    time             V_t
    drift            (alpha - delta x) V_x
    diffusion        (sigma(alpha)^2 + gamma(L)^2) V_xx / 2
    filter_decay     - sum_{k,j} beta_k z^{k,j} dV/dz^{k,j}
    state_jumps      lambda^S (E[V(x - M^S, z + e_S, zeta)] - V)
    action_jumps     lambda^A (E[V(x, z + e_A, zeta - M^A)] - V)    (zeta unchanged: Pure Human)
    running_reward   f(x)
    operating_cost   - c_i                      (k0 + ka a^2 + ke e^2, or k_AI + a_hat^2)
    qv_penalty       - (eta / 2) (sigma(alpha)^2 + gamma(L)^2 + lambda^S E[(M^S)^2])
    error_drift      - theta0 zeta V_zeta                                 (oracle only)
    error_diffusion  (theta1 s(L))^2 V_zetazeta / 2                       (oracle only)
    switching        nu (V_{1-i} - V_i - chi) - (kappa / 2) nu^2          (oracle only)

with ``lambda^j = mu_j + (1 - e_bar) sum_l A_jl H^l``, ``H^l = sum_k w_k z^{k,l}`` over the
active filters (non-zero kernel weight; the others never change an intensity, so they are not
inputs), ``L = lambda^S + lambda^A``. ``e_S`` (``e_A``) adds 1 to every state-channel
(action-channel) filter. Expectations over the uniform marks use Gauss-Legendre quadrature.

Greedy controls (:meth:`BenchmarkHJB.greedy_controls`) maximise the same Hamiltonian, computed
from detached derivatives (envelope theorem: the gradient of ``sup_u H(u, p)`` in ``p`` is
``dH/dp`` at the maximiser, so the controls are constants for back-propagation):

* human action: the best of ``0``, ``a_max`` and the clipped stationary point of
  ``a V_x + (V_xx / 2 - eta / 2) sigma(a)^2 - ka a^2`` (the only ``a``-dependent part);
* human effort: the best of the grid ``0, 0.1, ..., 1`` (times ``e_max``), then three local
  refinements comparing ``e - h, e, e + h`` for ``h = 0.05, 0.025, 0.0125``; ``a`` and ``e``
  enter the Hamiltonian in separate terms, so they are maximised separately;
* switching intensity: ``nu* = clip((V_{1-i} - V_i - chi) / kappa, 0, nu_max)``.

Value functions are callables ``V(s) -> [B]`` on input rows ``s`` laid out as
``[t, x, (zeta), z^S_1..z^S_K, z^A_1..z^A_K]`` (:meth:`BenchmarkHJB.inputs`); derivatives are
taken by autograd.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields, replace

import numpy as np
import torch

from oversight_rl.physics.kernel import fit_kernel
from oversight_rl.physics.params import ModelParams
from oversight_rl.physics.recommender import NominalRecommender
from oversight_rl.physics.regimes import AI, HUMAN

ValueFunction = Callable[[torch.Tensor], torch.Tensor]
REGIME_NAMES = {HUMAN: "human", AI: "ai"}
EFFORT_GRID_POINTS = 11  # 0, 0.1, ..., 1
EFFORT_REFINEMENTS = (0.05, 0.025, 0.0125)


def uniform_quadrature(
    low: float, high: float, points: int, dtype=torch.float64, device=None
) -> tuple[torch.Tensor, torch.Tensor]:
    """Gauss-Legendre nodes and weights for ``E[h(M)]``, ``M ~ Uniform[low, high]``.

    Exact for polynomials of degree ``2 points - 1``; the weights sum to one.

    Examples:
        >>> nodes, weights = uniform_quadrature(0.1, 0.45, 3)
        >>> round(float((weights * nodes**2).sum()), 10) == round((0.01 + 0.045 + 0.2025) / 3, 10)
        True
    """
    if points < 1:
        raise ValueError(f"quadrature points must be >= 1, got {points}")
    if not high > low:
        raise ValueError(f"uniform quadrature needs high > low, got [{low}, {high}]")
    x, w = np.polynomial.legendre.leggauss(int(points))
    nodes = low + (high - low) * (x + 1.0) / 2.0
    return (torch.as_tensor(nodes, dtype=dtype, device=device),
            torch.as_tensor(w / 2.0, dtype=dtype, device=device))


@dataclass
class StatePoints:
    """A batch of states ``(t, x, z, zeta)``.

    Attributes:
        t: time ``[B]``.
        x: project quality ``[B]``.
        z: the *active* filters ``[B, 2, K]`` (channel S first).
        zeta: recommendation error ``[B]`` (oracle only; None for the Pure Human problem).
    """

    t: torch.Tensor
    x: torch.Tensor
    z: torch.Tensor
    zeta: torch.Tensor | None = None

    def __len__(self) -> int:
        return self.t.shape[0]

    def chunk(self, start: int, stop: int) -> StatePoints:
        cut = {f.name: getattr(self, f.name) for f in fields(self)}
        return StatePoints(**{k: None if v is None else v[start:stop] for k, v in cut.items()})

    def to(self, dtype: torch.dtype) -> StatePoints:
        return StatePoints(*(None if v is None else v.to(dtype) for v in
                             (self.t, self.x, self.z, self.zeta)))


@dataclass
class Local:
    """Everything the Hamiltonian of one regime needs at a batch of points (each ``[B]``).

    ``drive_state``, ``drive_action`` are ``sum_l A_jl H^l`` (the intensity excess before the
    effort factor); ``filter_decay`` is the whole filter-decay term; ``jump_state`` and
    ``jump_action`` are the expected value changes at an incident; ``value_other`` is
    ``V_{1-i}`` (oracle); ``a_hat`` the implemented AI action (AI regime).
    """

    x: torch.Tensor
    drive_state: torch.Tensor
    drive_action: torch.Tensor
    value: torch.Tensor
    v_t: torch.Tensor
    v_x: torch.Tensor
    v_xx: torch.Tensor
    filter_decay: torch.Tensor
    jump_state: torch.Tensor
    jump_action: torch.Tensor
    zeta: torch.Tensor | None = None
    v_zeta: torch.Tensor | None = None
    v_zetazeta: torch.Tensor | None = None
    value_other: torch.Tensor | None = None
    a_hat: torch.Tensor | None = None

    def _map(self, fn) -> Local:
        return replace(self, **{f.name: fn(getattr(self, f.name)) for f in fields(self)
                                if getattr(self, f.name) is not None})

    def detach(self) -> Local:
        return self._map(torch.Tensor.detach)

    def column(self) -> Local:
        """Every field as ``[B, 1]``, to broadcast against ``[B, m]`` candidate controls."""
        return self._map(lambda v: v.unsqueeze(-1))


@dataclass
class Controls:
    """Greedy controls of one regime (each ``[B]``)."""

    action: torch.Tensor
    effort: torch.Tensor
    switch: torch.Tensor


@dataclass
class Residual:
    """The residual of one regime, its named terms and the greedy controls used."""

    terms: dict[str, torch.Tensor]
    controls: Controls

    @property
    def total(self) -> torch.Tensor:
        return sum(self.terms.values())


class BenchmarkHJB:
    """Shared machinery of the two benchmark HJB systems (see the module docstring).

    Args:
        params: model parameters (every coefficient, including the sensitivity multipliers).
        quadrature: Gauss-Legendre points for the uniform marks (3 in training, 5 in audits).
        effort_grid_points: points of the coarse effort grid on ``[0, e_max]``.
        effort_refinements: local refinement steps (fractions of ``e_max``).
    """

    regimes: tuple[int, ...] = (HUMAN,)
    with_error: bool = False  # the state includes the recommendation error zeta
    switching: bool = False
    starts: tuple[str, ...] = ("human_start",)
    offset: float = -12.0  # the ansatz constant c of the spec

    def __init__(
        self,
        params: ModelParams,
        quadrature: int = 3,
        effort_grid_points: int = EFFORT_GRID_POINTS,
        effort_refinements: Sequence[float] = EFFORT_REFINEMENTS,
    ) -> None:
        if effort_grid_points < 2:
            raise ValueError(f"effort_grid_points must be >= 2, got {effort_grid_points}")
        self.params = params
        self.quadrature = int(quadrature)
        uniform_quadrature(params.state_mark_low, params.state_mark_high, self.quadrature)
        kernel = fit_kernel(params)
        self.active = torch.as_tensor(kernel.active, dtype=torch.long)
        self.rates = torch.as_tensor(kernel.rates[kernel.active], dtype=torch.float64)
        self.kernel_weights = torch.as_tensor(kernel.weights[kernel.active], dtype=torch.float64)
        self.excitation = torch.as_tensor(params.excitation_matrix, dtype=torch.float64)
        self.n_filters = len(kernel.active)
        self.effort_grid = torch.linspace(0.0, params.effort_max, int(effort_grid_points),
                                          dtype=torch.float64)
        self.effort_refinements = tuple(float(h) * params.effort_max for h in effort_refinements)

    # ------------------------------------------------------------------ layout
    @property
    def filter_column(self) -> int:
        """Index of the first filter column of the input rows."""
        return 3 if self.with_error else 2

    @property
    def in_features(self) -> int:
        return self.filter_column + 2 * self.n_filters

    def inputs(self, points: StatePoints) -> torch.Tensor:
        """Input rows ``[t, x, (zeta), z^S, z^A]`` ``[B, in_features]``."""
        if points.z.shape[1:] != (2, self.n_filters):
            raise ValueError(
                f"z must be the active filters [B, 2, {self.n_filters}], got "
                f"{tuple(points.z.shape)}"
            )
        columns = [points.t[:, None], points.x[:, None]]
        if self.with_error:
            if points.zeta is None:
                raise ValueError(f"{type(self).__name__} needs the recommendation error zeta")
            columns.append(points.zeta[:, None])
        return torch.cat([*columns, points.z.flatten(1)], dim=1)

    def drive(self, z: torch.Tensor) -> torch.Tensor:
        """``sum_l A_jl H^l`` ``[B, 2]`` with ``H^l = sum_k w_k z^{k,l}``."""
        h = (z * self.kernel_weights.to(z)).sum(-1)
        return h @ self.excitation.to(z).T

    # ------------------------------------------------------------------ the Hamiltonian
    def hamiltonian_terms(
        self,
        regime: int,
        loc: Local,
        action: torch.Tensor,
        effort: torch.Tensor,
        switch: torch.Tensor,
    ) -> dict[str, torch.Tensor]:
        """The named terms of ``V_t + H`` (module docstring); their sum is the residual.

        Every argument broadcasts (``loc.column()`` against ``[B, m]`` candidate controls).
        ``action`` and ``effort`` are used in Human mode only, ``switch`` in the oracle only.
        """
        p = self.params
        human = regime == HUMAN
        alpha = action if human else loc.a_hat
        keep = 1.0 - (effort if human else p.ai_effort)
        lam_s = p.baseline_state + keep * loc.drive_state
        lam_a = p.baseline_action + keep * loc.drive_action
        big_l = lam_s + lam_a
        sigma = p.sigma0 + p.sigma1 * alpha
        gamma = p.gamma0 + p.gamma1 * big_l / (1.0 + big_l)
        variance = sigma * sigma + gamma * gamma
        if human:
            cost = (p.human_fixed_cost_scaled + p.human_action_cost * action * action
                    + p.human_effort_cost * effort * effort)
        else:
            cost = p.ai_fixed_cost + alpha * alpha
        terms = {
            "time": loc.v_t,
            "drift": (alpha - p.delta * loc.x) * loc.v_x,
            "diffusion": 0.5 * variance * loc.v_xx,
            "filter_decay": loc.filter_decay,
            "state_jumps": lam_s * loc.jump_state,
            "action_jumps": lam_a * loc.jump_action,
            "running_reward": p.running_reward(loc.x),
            "operating_cost": -cost,
            "qv_penalty": -0.5 * p.qv_penalty * (variance + lam_s * p.state_mark_second_moment),
        }
        if self.with_error:
            error_vol = p.error_vol_scale * (
                p.error_vol_base + p.error_vol_gain * big_l / (p.error_vol_half + big_l)
            )
            terms["error_drift"] = -p.error_reversion * loc.zeta * loc.v_zeta
            terms["error_diffusion"] = 0.5 * error_vol * error_vol * loc.v_zetazeta
        if self.switching:
            gain = loc.value_other - loc.value - p.switch_fee_scaled
            terms["switching"] = switch * gain - 0.5 * p.switch_rate_cost * switch * switch
        return terms

    def hamiltonian(self, regime: int, loc: Local, action, effort, switch) -> torch.Tensor:
        return sum(self.hamiltonian_terms(regime, loc, action, effort, switch).values())

    # ------------------------------------------------------------------ greedy controls
    def stationary_action(self, v_x: torch.Tensor, v_xx: torch.Tensor) -> torch.Tensor:
        """Stationary point of ``a V_x + (V_xx/2 - eta/2) sigma(a)^2 - ka a^2``, clipped to
        ``[0, a_max]``; 0 where that function is not concave (the endpoints then win)."""
        p = self.params
        q = v_xx - p.qv_penalty
        curvature = 2.0 * p.human_action_cost - q * p.sigma1 * p.sigma1
        point = (v_x + q * p.sigma0 * p.sigma1) / torch.where(curvature > 0, curvature, torch.inf)
        return point.clamp(0.0, p.action_max)

    def switching_intensity(self, value: torch.Tensor, value_other: torch.Tensor) -> torch.Tensor:
        """``nu* = clip((V_{1-i} - V_i - chi) / kappa, 0, nu_max)``, the maximiser of
        ``nu (V_{1-i} - V_i - chi) - (kappa / 2) nu^2``."""
        p = self.params
        gain = value_other - value - p.switch_fee_scaled
        return (gain / p.switch_rate_cost).clamp(0.0, p.switch_rate_max)

    def _best(self, regime, col: Local, candidates, action=None, effort=None) -> torch.Tensor:
        """The candidate (``[B, m]``) with the largest Hamiltonian, first on ties."""
        zero = torch.zeros_like(candidates)
        h = self.hamiltonian(
            regime, col,
            candidates if action is None else action[:, None],
            candidates if effort is None else effort[:, None],
            zero,
        )
        return candidates.gather(1, h.argmax(1, keepdim=True)).squeeze(1)

    def greedy_controls(self, regime: int, loc: Local) -> Controls:
        """Maximisers of the Hamiltonian of ``regime`` (``loc`` should be detached).

        In AI mode ``action`` is ``a_hat`` and ``effort`` is eps (neither is a choice).
        """
        p = self.params
        if self.switching:
            switch = self.switching_intensity(loc.value, loc.value_other)
        else:
            switch = torch.zeros_like(loc.value)
        if regime != HUMAN:
            return Controls(loc.a_hat, torch.full_like(loc.value, p.ai_effort), switch)
        col = loc.column()
        a_candidates = torch.stack(
            [torch.zeros_like(loc.v_x), torch.full_like(loc.v_x, p.action_max),
             self.stationary_action(loc.v_x, loc.v_xx)], dim=1,
        )
        action = self._best(regime, col, a_candidates, effort=torch.zeros_like(loc.v_x))
        grid = self.effort_grid.to(loc.value).expand(len(loc.value), -1)
        effort = self._best(regime, col, grid, action=action)
        for h in self.effort_refinements:
            near = torch.stack([effort - h, effort, effort + h], dim=1).clamp(0.0, p.effort_max)
            effort = self._best(regime, col, near, action=action)
        return Controls(action, effort, switch)

    # ------------------------------------------------------------------ derivatives and jumps
    def _jump_shifts(self, quadrature: int, dtype, device):
        """Input shifts of the post-incident states ``[Q_S + Q_A, d]`` and the quadrature
        weights of each group: a state incident at each state-mark node (``x - m``, every
        state filter + 1), then an action incident at each action-mark node (``zeta - m``,
        every action filter + 1; oracle) or the single action incident (Pure Human, no zeta)."""
        p, k, f0 = self.params, self.n_filters, self.filter_column
        s_nodes, s_w = uniform_quadrature(p.state_mark_low, p.state_mark_high, quadrature,
                                          dtype, device)
        if self.with_error:
            a_nodes, a_w = uniform_quadrature(p.action_mark_low, p.action_mark_high, quadrature,
                                              dtype, device)
        else:
            a_nodes, a_w = None, torch.ones(1, dtype=dtype, device=device)
        shifts = torch.zeros(len(s_w) + len(a_w), self.in_features, dtype=dtype, device=device)
        shifts[:len(s_w), 1] = -s_nodes
        shifts[:len(s_w), f0:f0 + k] = 1.0
        if a_nodes is not None:
            shifts[len(s_w):, 2] = -a_nodes
        shifts[len(s_w):, f0 + k:f0 + 2 * k] = 1.0
        return shifts, s_w, a_w

    def _one_local(
        self,
        value_fn: ValueFunction,
        points: StatePoints,
        quadrature: int,
        create_graph: bool,
    ) -> Local:
        s = self.inputs(points).detach().requires_grad_(True)
        v = value_fn(s)
        (grad,) = torch.autograd.grad(v.sum(), s, create_graph=True)
        v_t, v_x = grad[:, 0], grad[:, 1]
        v_z = grad[:, self.filter_column:].reshape(len(points), 2, self.n_filters)
        (d_x,) = torch.autograd.grad(v_x.sum(), s, create_graph=create_graph,
                                     retain_graph=self.with_error or create_graph)
        extra = {}
        if self.with_error:
            v_zeta = grad[:, 2]
            (d_zeta,) = torch.autograd.grad(v_zeta.sum(), s, create_graph=create_graph,
                                            retain_graph=create_graph)
            extra = {"zeta": points.zeta, "v_zeta": v_zeta, "v_zetazeta": d_zeta[:, 2]}
        shifts, s_w, a_w = self._jump_shifts(quadrature, s.dtype, s.device)
        rows = (s.detach().unsqueeze(0) + shifts.unsqueeze(1)).reshape(-1, s.shape[1])
        with torch.set_grad_enabled(create_graph):  # one network call for every jump
            shifted = value_fn(rows).reshape(len(shifts), len(points))
        jump_state = (s_w[:, None] * shifted[:len(s_w)]).sum(0) - v
        jump_action = (a_w[:, None] * shifted[len(s_w):]).sum(0) - v
        drive = self.drive(points.z)
        decay = -(self.rates.to(s) * points.z * v_z).sum((1, 2))
        return Local(
            x=points.x, drive_state=drive[:, 0], drive_action=drive[:, 1], value=v, v_t=v_t,
            v_x=v_x, v_xx=d_x[:, 1], filter_decay=decay, jump_state=jump_state,
            jump_action=jump_action, **extra,
        )

    def local(
        self,
        values: Sequence[ValueFunction],
        points: StatePoints,
        quadrature: int | None = None,
        create_graph: bool = True,
        regimes: Sequence[int] | None = None,
    ) -> dict[int, Local]:
        """Values, derivatives and expected jumps of each regime's value at ``points``.

        Args:
            values: one value function per regime, indexed by regime (``[W]`` for the Pure
                Human problem, ``[V_0, V_1]`` for the oracle).
            points: the states.
            quadrature: Gauss-Legendre points (default: the system's).
            create_graph: keep the graph for back-propagation into the parameters (training);
                False for deployment and audits.
            regimes: the regimes whose :class:`Local` is needed (default: all); the others'
                values are still evaluated where a switching term needs them.
        """
        if len(values) != len(self.regimes):
            raise ValueError(f"{type(self).__name__} needs {len(self.regimes)} value "
                             f"function(s), got {len(values)}")
        q = self.quadrature if quadrature is None else int(quadrature)
        wanted = self.regimes if regimes is None else tuple(regimes)
        return {r: self._one_local(values[r], points, q, create_graph) for r in wanted}

    def residual(
        self, values: Sequence[ValueFunction], points: StatePoints, quadrature: int | None = None,
        create_graph: bool = True,
    ) -> dict[int, Residual]:
        """The residual of each regime, with its terms and the greedy controls used."""
        locs = self.local(values, points, quadrature, create_graph)
        return {r: self._residual(r, loc) for r, loc in locs.items()}

    def _residual(self, regime: int, loc: Local) -> Residual:
        controls = self.greedy_controls(regime, loc.detach())
        terms = self.hamiltonian_terms(regime, loc, controls.action, controls.effort,
                                       controls.switch)
        return Residual(terms, controls)

    def loss(
        self, values: Sequence[ValueFunction], points: StatePoints, scale: float = 10.0
    ) -> torch.Tensor:
        """``mean over points of 0.5 sum_i (residual_i / scale)^2`` (spec: scale 10)."""
        residuals = self.residual(values, points)
        return 0.5 * sum((r.total / scale).square() for r in residuals.values()).mean()


class PureHumanHJB(BenchmarkHJB):
    """The fixed-Human problem: ``I = 0``, ``nu = 0`` forever, ``(a, e)`` optimised, state
    ``(t, x, z)``; ``W(T, x, z) = g(x)``.

    Examples:
        >>> from oversight_rl.dgm.network import DGMValue
        >>> hjb = PureHumanHJB(ModelParams())
        >>> hjb.in_features  # t, x and 2 x 5 active filters
        12
        >>> w = DGMValue(hjb.params, hjb.in_features, width=8, offset=hjb.offset)
        >>> points = StatePoints(torch.rand(5) * 8, torch.randn(5), torch.rand(5, 2, 5))
        >>> hjb.residual([w], points)[0].total.shape
        torch.Size([5])
    """


class OracleHJB(BenchmarkHJB):
    """The full-information oracle: coupled ``V_0`` (Human) and ``V_1`` (AI) on
    ``(t, x, z, zeta)`` with relaxed switching in both regimes.

    Args:
        params: model parameters.
        recommender: the nominal recommender ``a*`` of the AI regime (built if None).
        quadrature, effort_grid_points, effort_refinements: as :class:`BenchmarkHJB`.

    Examples:
        >>> hjb = OracleHJB(ModelParams())  # doctest: +SKIP
        >>> hjb.in_features  # t, x, zeta and 2 x 5 active filters  # doctest: +SKIP
        13
    """

    regimes = (HUMAN, AI)
    with_error = True
    switching = True
    starts = ("ai_start", "human_start")
    offset = -8.0

    def __init__(
        self,
        params: ModelParams,
        recommender: NominalRecommender | None = None,
        quadrature: int = 3,
        effort_grid_points: int = EFFORT_GRID_POINTS,
        effort_refinements: Sequence[float] = EFFORT_REFINEMENTS,
    ) -> None:
        super().__init__(params, quadrature, effort_grid_points, effort_refinements)
        self.recommender = recommender if recommender is not None else NominalRecommender(params)

    def implemented_ai_action(self, points: StatePoints) -> torch.Tensor:
        """``a_hat = clip(a*(t, x) + zeta, 0, a_max)``."""
        a_star = self.recommender.action(points.t, points.x)
        return (a_star + points.zeta).clamp(0.0, self.params.action_max)

    def local(self, values, points, quadrature=None, create_graph=True, regimes=None):
        locs = super().local(values, points, quadrature, create_graph, regimes)
        value = {r: loc.value for r, loc in locs.items()}
        for r in set(self.regimes) - set(locs):  # only the value, for the switching gain
            with torch.set_grad_enabled(create_graph):
                value[r] = values[r](self.inputs(points))
        out = {r: replace(loc, value_other=value[1 - r]) for r, loc in locs.items()}
        if AI in out:
            a_hat = self.implemented_ai_action(points.to(torch.float64)).to(points.x.dtype)
            out[AI] = replace(out[AI], a_hat=a_hat)
        return out
