"""HJB residuals of the benchmarks against hand-computed generators, greedy controls against
brute-force maximisation, quadrature exactness and bad input."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from oversight_rl.dgm.hjb import (
    Local,
    OracleHJB,
    PureHumanHJB,
    StatePoints,
    uniform_quadrature,
)
from oversight_rl.physics.kernel import fit_kernel
from oversight_rl.physics.params import ModelParams
from oversight_rl.physics.regimes import AI, HUMAN

F64 = torch.float64
# sensitivity multipliers away from 1 so that a missing multiplier changes the numbers
PARAMS = ModelParams(excitation_scale=1.5, human_cost_scale=1.25, switch_fee_scale=2.0)


@pytest.fixture(scope="module")
def oracle(recommender):
    return OracleHJB(PARAMS, recommender)


def random_points(n: int, k: int, seed: int, with_error: bool) -> StatePoints:
    g = torch.Generator().manual_seed(seed)
    return StatePoints(
        t=8.0 * torch.rand(n, generator=g, dtype=F64),
        x=-2.0 + 5.0 * torch.rand(n, generator=g, dtype=F64),
        z=3.0 * torch.rand(n, 2, k, generator=g, dtype=F64),
        zeta=(-1.0 + 1.5 * torch.rand(n, generator=g, dtype=F64)) if with_error else None,
    )


class Quadratic:
    """``V = a0 + at t + b x + q x^2/2 + kap t x + c . z + d zeta + r zeta^2/2`` with its
    derivatives written out by hand."""

    def __init__(self, k: int, seed: int, with_error: bool) -> None:
        g = torch.Generator().manual_seed(seed)
        self.a0, self.at, self.b, self.q, self.kap, self.d, self.r = (
            (torch.rand(7, generator=g, dtype=F64) - 0.5) * torch.tensor([20, 6, 4, 3, 0.5, 2, 3])
        ).tolist()
        self.c = (torch.rand(2, k, generator=g, dtype=F64) - 0.5)
        self.k, self.with_error = k, with_error

    def split(self, s):
        t, x = s[:, 0], s[:, 1]
        zeta = s[:, 2] if self.with_error else torch.zeros_like(t)
        z = s[:, 3 if self.with_error else 2:].reshape(-1, 2, self.k)
        return t, x, zeta, z

    def __call__(self, s: torch.Tensor) -> torch.Tensor:
        t, x, zeta, z = self.split(s)
        v = (self.a0 + self.at * t + self.b * x + 0.5 * self.q * x * x + self.kap * t * x
             + (self.c * z).sum((1, 2)))
        if self.with_error:
            v = v + self.d * zeta + 0.5 * self.r * zeta * zeta
        return v

    def expected_derivatives(self, pts: StatePoints, p: ModelParams, rates: torch.Tensor) -> dict:
        x, t = pts.x, pts.t
        v_x = self.b + self.q * x + self.kap * t
        m1s = 0.5 * (p.state_mark_low + p.state_mark_high)
        m1a = 0.5 * (p.action_mark_low + p.action_mark_high)
        m2a = (p.action_mark_low**2 + p.action_mark_low * p.action_mark_high
               + p.action_mark_high**2) / 3
        out = {
            "v_t": self.at + self.kap * x,
            "v_x": v_x,
            "v_xx": torch.full_like(x, self.q),
            "filter_decay": -(rates * pts.z * self.c).sum((1, 2)),
            # E[V(x - M, z + e_S)] - V: the quadratic integrates exactly
            "jump_state": -v_x * m1s + 0.5 * self.q * p.state_mark_second_moment
            + self.c[0].sum(),
            "jump_action": self.c[1].sum() + torch.zeros_like(x),
        }
        if self.with_error:
            out["v_zeta"] = self.d + self.r * pts.zeta
            out["v_zetazeta"] = torch.full_like(x, self.r)
            out["jump_action"] = out["jump_action"] - out["v_zeta"] * m1a + 0.5 * self.r * m2a
        return out


def expected_terms(p: ModelParams, regime: int, pts: StatePoints, d: dict, v, v_other,
                   a, e, nu, a_hat, with_error: bool) -> dict:
    """The terms of docs/model.md section 6 from the hand-computed derivatives."""
    kernel = fit_kernel(p)
    w = torch.as_tensor(kernel.weights[kernel.active], dtype=F64)
    big_a = torch.as_tensor(p.excitation_matrix, dtype=F64)
    h = (pts.z * w).sum(-1)  # H^j [n, 2]
    alpha = a if regime == HUMAN else a_hat
    keep = (1 - e)[:, None] if regime == HUMAN else 1 - p.ai_effort
    lam = torch.tensor([0.35, 0.25], dtype=F64) + keep * (h @ big_a.T)
    big_l = lam.sum(-1)
    sigma = p.sigma0 + p.sigma1 * alpha
    gamma = p.gamma0 + p.gamma1 * big_l / (1 + big_l)
    cost = (p.human_cost_scale * p.human_fixed_cost + p.human_action_cost * a**2
            + p.human_effort_cost * e**2) if regime == HUMAN else p.ai_fixed_cost + a_hat**2
    terms = {
        "time": d["v_t"],
        "drift": (alpha - p.delta * pts.x) * d["v_x"],
        "diffusion": 0.5 * (sigma**2 + gamma**2) * d["v_xx"],
        "filter_decay": d["filter_decay"],
        "state_jumps": lam[:, 0] * d["jump_state"],
        "action_jumps": lam[:, 1] * d["jump_action"],
        "running_reward": 0.1 * pts.x + 0.05 * torch.tanh(pts.x - 1),
        "operating_cost": -cost,
        "qv_penalty": -25.0 * (sigma**2 + gamma**2 + lam[:, 0] * 0.0858333333333333),
    }
    if with_error:
        s_l = 0.0125 + 0.0775 * big_l / (0.75 + big_l)
        terms["error_drift"] = -2.0 * pts.zeta * d["v_zeta"]
        terms["error_diffusion"] = 0.5 * (2.0 * s_l) ** 2 * d["v_zetazeta"]
        terms["switching"] = nu * (v_other - v - 0.2 * p.switch_fee_scale) - 0.15 * nu**2
    return terms


def test_pure_human_residual_term_by_term():
    hjb = PureHumanHJB(PARAMS)
    assert hjb.in_features == 2 + 2 * 5  # only the 5 active filters of each channel
    pts = random_points(64, hjb.n_filters, 0, with_error=False)
    w = Quadratic(hjb.n_filters, 1, with_error=False)
    res = hjb.residual([w], pts)[HUMAN]
    d = w.expected_derivatives(pts, PARAMS, hjb.rates)
    c = res.controls
    assert torch.equal(c.switch, torch.zeros_like(c.switch))
    expected = expected_terms(PARAMS, HUMAN, pts, d, None, None, c.action, c.effort, None,
                              None, with_error=False)
    assert set(res.terms) == set(expected)
    for name, value in expected.items():
        torch.testing.assert_close(res.terms[name], value, rtol=1e-10, atol=1e-10, msg=name)
    torch.testing.assert_close(res.total, sum(expected.values()), rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("regime", [HUMAN, AI])
def test_oracle_residual_term_by_term(oracle, recommender, regime):
    pts = random_points(64, oracle.n_filters, 2, with_error=True)
    v = [Quadratic(oracle.n_filters, 3, True), Quadratic(oracle.n_filters, 4, True)]
    res = oracle.residual(v, pts)[regime]
    d = v[regime].expected_derivatives(pts, PARAMS, oracle.rates)
    rows = oracle.inputs(pts)
    a_hat = (recommender.action(pts.t, pts.x) + pts.zeta).clamp(0, 1)
    c = res.controls
    expected = expected_terms(PARAMS, regime, pts, d, v[regime](rows), v[1 - regime](rows),
                              c.action, c.effort, c.switch, a_hat, with_error=True)
    assert set(res.terms) == set(expected)
    for name, value in expected.items():
        torch.testing.assert_close(res.terms[name], value, rtol=1e-10, atol=1e-10, msg=name)
    if regime == AI:
        torch.testing.assert_close(c.action, a_hat)
        assert bool((c.effort == PARAMS.ai_effort).all())


def test_quadrature_is_exact_for_degree_five():
    lo, hi = 0.35, 0.85
    nodes, weights = uniform_quadrature(lo, hi, 3)
    torch.testing.assert_close(weights.sum(), torch.tensor(1.0, dtype=F64))
    for k in range(6):
        exact = (hi ** (k + 1) - lo ** (k + 1)) / ((k + 1) * (hi - lo))
        torch.testing.assert_close((weights * nodes**k).sum().item(), exact, rtol=1e-13, atol=0)
    nodes, weights = uniform_quadrature(lo, hi, 3)
    assert abs((weights * nodes**6).sum().item() - (hi**7 - lo**7) / (7 * (hi - lo))) > 1e-9


def random_local(n: int, seed: int, with_error: bool) -> Local:
    """Random but realistic derivatives (V_x of order 1, V_xx of both signs, jump values
    negative), float64."""
    g = torch.Generator().manual_seed(seed)

    def u(lo, hi):
        return lo + (hi - lo) * torch.rand(n, generator=g, dtype=F64)

    zeros = torch.zeros(n, dtype=F64)
    return Local(
        x=u(-3, 4), drive_state=u(0, 3), drive_action=u(0, 3), value=u(-80, -40), v_t=zeros,
        v_x=u(-1, 3), v_xx=u(-40, 80), filter_decay=zeros, jump_state=u(-2, 0),
        jump_action=u(-1.5, 0), zeta=u(-1, 0.5) if with_error else None,
        v_zeta=u(-1, 1) if with_error else None, v_zetazeta=u(-20, 20) if with_error else None,
        value_other=u(-80, -40) if with_error else None,
    )


@pytest.mark.parametrize("system", ["pure_human", "oracle"])
def test_greedy_controls_match_brute_force(system, oracle):
    hjb = PureHumanHJB(PARAMS) if system == "pure_human" else oracle
    loc = random_local(200, 5, hjb.with_error)
    c = hjb.greedy_controls(HUMAN, loc)
    col = loc.column()
    zero = torch.zeros(len(loc.x), 1, dtype=F64)

    # action: closed form against a grid of step 1e-4 (a and e enter separate terms)
    grid = torch.linspace(0, 1, 10001, dtype=F64).expand(len(loc.x), -1)
    h_grid = hjb.hamiltonian(HUMAN, col, grid, zero, zero).max(1).values
    h_best = hjb.hamiltonian(HUMAN, loc, c.action, torch.zeros_like(c.action), zero[:, 0])
    # the closed form is the exact maximiser: at least the grid maximum, up to rounding
    assert bool((h_best >= h_grid - 1e-9 * h_grid.abs()).all())

    # effort: grid + refinements land within the last step h of the maximiser, so their
    # Hamiltonian is within max|H''| h^2 / 2 of the maximum (H smooth in e, unimodal here)
    fine = torch.linspace(0, 1, 20001, dtype=F64).expand(len(loc.x), -1)
    h_fine = hjb.hamiltonian(HUMAN, col, c.action[:, None], fine, zero)
    h_max, where = h_fine.max(1)
    step = 5e-5
    second_difference = (h_fine[:, 2:] - 2 * h_fine[:, 1:-1] + h_fine[:, :-2]) / step**2
    curvature = second_difference.abs().max(1).values
    bound = 0.5 * curvature * 0.0125**2 + 1e-9 * h_max.abs()
    h_effort = hjb.hamiltonian(HUMAN, loc, c.action, c.effort, zero[:, 0])
    gap = h_max - h_effort
    assert bool((gap <= bound).all()), f"worst gap {float((gap - bound).max()):.3g} over bound"
    assert bool(((c.effort - fine[0, where]).abs() <= 0.0125 + 1e-12).all())
    # the grid alone (no refinement) would be clearly worse somewhere: the refinement matters
    coarse = torch.linspace(0, 1, 11, dtype=F64).expand(len(loc.x), -1)
    h_coarse = hjb.hamiltonian(HUMAN, col, c.action[:, None], coarse, zero).max(1).values
    assert bool((h_effort > h_coarse + 1e-6).any())


def test_switching_intensity_matches_brute_force(oracle):
    loc = random_local(400, 6, True)
    c = oracle.greedy_controls(HUMAN, loc)
    col = loc.column()
    grid = torch.linspace(0, PARAMS.switch_rate_max, 40001, dtype=F64).expand(len(loc.x), -1)
    a, e = c.action[:, None], c.effort[:, None]
    terms = oracle.hamiltonian_terms(HUMAN, col, a, e, grid)["switching"]
    best = grid[0, terms.argmax(1)]
    assert bool(((c.switch - best).abs() <= 1e-4 + 1e-12).all())
    assert bool((c.switch == 0).any()) and bool((c.switch > 0).any())


def test_bad_inputs_raise(oracle):
    pts = random_points(4, oracle.n_filters, 0, with_error=False)
    with pytest.raises(ValueError, match="zeta"):
        oracle.inputs(pts)
    with pytest.raises(ValueError, match="active filters"):
        PureHumanHJB(PARAMS).inputs(StatePoints(pts.t, pts.x, torch.zeros(4, 2, 20)))
    with pytest.raises(ValueError, match="2 value"):
        oracle.residual([lambda s: s[:, 0]], random_points(4, oracle.n_filters, 0, with_error=True))
    with pytest.raises(ValueError, match="quadrature"):
        uniform_quadrature(0.1, 0.45, 0)
    with pytest.raises(ValueError, match="high > low"):
        uniform_quadrature(0.45, 0.1, 3)


def test_zero_drive_gives_zero_effort():
    """Without excitation effort buys nothing and costs ke e^2: the greedy effort is 0."""
    hjb = PureHumanHJB(PARAMS)
    loc = random_local(50, 7, False)
    loc.drive_state.zero_()
    loc.drive_action.zero_()
    assert bool((hjb.greedy_controls(HUMAN, loc).effort == 0).all())


def test_weights_are_those_of_the_kernel_fit():
    hjb = PureHumanHJB(PARAMS)
    kernel = fit_kernel(PARAMS)
    np.testing.assert_array_equal(hjb.active.numpy(), kernel.active)
    assert bool((hjb.kernel_weights > 0).all())
