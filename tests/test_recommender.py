"""Tests of the nominal AI recommender (docs/model.md section 4)."""

from __future__ import annotations

import time

import numpy as np
import pytest
import torch
from scipy.integrate import quad

from oversight_rl.physics.params import ModelParams
from oversight_rl.physics.recommender import (
    AI_ACTION_COST,
    NominalRecommender,
    _action_terms,
    _scheme_policy,
    asymptotic_slope,
    control_hamiltonian,
    default_cache_dir,
    greedy_action,
    solve_hjb,
    tail_action,
)

BASELINE = ModelParams()
# a non-baseline model: wider action box, control-sensitive volatility, weaker QV penalty
OTHER = ModelParams(action_max=2.0, sigma0=0.1, sigma1=0.3, qv_penalty=10.0)


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("recommender_cache")


@pytest.fixture(scope="module")
def recommender(cache_dir) -> NominalRecommender:
    """The default-resolution recommender, solved once and written to a temporary cache."""
    return NominalRecommender(cache_dir=cache_dir)


def test_refinement_moves_a_star_at_origin_by_less_than_1e4(recommender):
    # x_max = 8 keeps the solves cheap; the boundary does not reach x = 0 (checked below)
    coarse = solve_hjb(dx=0.01, dt=0.005, x_max=8.0, x_out=0.5)
    fine = solve_hjb(dx=0.005, dt=0.0025, x_max=8.0, x_out=0.5)
    i, j = np.argmin(np.abs(coarse.x_grid)), np.argmin(np.abs(fine.x_grid))
    assert coarse.x_grid[i] == fine.x_grid[j] == 0.0
    assert abs(fine.action[0, j] - coarse.action[0, i]) < 1e-4
    # the scheme is first order in t: halving dt moves v(0, 0) = -16.19 by about 2.2e-4
    assert abs(fine.value[0, j] - coarse.value[0, i]) < 5e-4
    # the default domain x_max = 20 gives the same numbers at the origin
    k = int(torch.argmin(recommender.x_grid.abs()))
    assert abs(recommender.table[0, k].item() - coarse.action[0, i]) < 1e-10
    assert abs(recommender.values[0, k].item() - coarse.value[0, i]) < 1e-10


def test_table_edges_against_affine_tail(recommender):
    t = recommender.t_grid.numpy()
    tail = tail_action(t, BASELINE)
    for edge in (0, -1):
        gap = recommender.table[:, edge].numpy() - tail
        # at T the greedy control of g' at |x| = 12 is the tail action up to sech^2(11) ~ 1e-9
        assert abs(gap[-1]) < 1e-8
        # late on, the gap is the first-order time error of the implicit scheme (O(dt))
        assert np.abs(gap[t >= 4.0]).max() < 1.5e-4
        # early on, the OU reversion carries paths from |x| = 12 towards the tanh kink at x = 1
        # before T, so v_x > p(t) and a* exceeds the tail action: by about 2.2e-3 at x = -12 and
        # 7e-4 at x = +12 at t = 0. This is the true solution, not a boundary artefact.
        assert gap.min() > -1e-6
        assert gap.max() < 3e-3
    assert recommender.table[0, 0].item() - tail[0] > 1e-3


@pytest.mark.parametrize("params", [BASELINE, OTHER], ids=["baseline", "other"])
def test_greedy_action_matches_brute_force(params):
    rng = np.random.default_rng(0)
    p = rng.uniform(-3.0, 3.0, 2000)
    # q beyond eta + 2 / sigma1^2 (1300 at the baseline) makes H convex in b
    q = np.concatenate([rng.uniform(-100.0, 100.0, 1000), rng.uniform(-3000.0, 3000.0, 1000)])
    b = greedy_action(p, q, params)
    grid = np.linspace(0.0, params.action_max, 20001)
    h_grid = control_hamiltonian(grid[:, None], p, q, params)
    assert np.all((b >= 0) & (b <= params.action_max))
    assert np.all(control_hamiltonian(b, p, q, params) >= h_grid.max(axis=0) - 1e-12)
    assert np.abs(b - grid[np.argmax(h_grid, axis=0)]).max() <= grid[1]


@pytest.mark.parametrize("params", [BASELINE, OTHER], ids=["baseline", "other"])
def test_scheme_policy_maximises_discrete_hamiltonian(params):
    rng = np.random.default_rng(1)
    n = 2000
    fwd, bwd = rng.uniform(-3.0, 3.0, (2, n))
    curv = rng.uniform(-3000.0, 3000.0, n)
    drift0 = -params.delta * rng.uniform(-5.0, 15.0, n)
    b = _scheme_policy(fwd, bwd, curv, drift0, params)

    def h(b):
        mu = b + drift0
        return np.maximum(mu, 0) * fwd + np.minimum(mu, 0) * bwd + _action_terms(b, curv, params)

    grid = np.linspace(0.0, params.action_max, 20001)[:, None]
    assert np.all(h(b) >= h(grid).max(axis=0) - 1e-12)


def test_tail_action_is_greedy_action_of_the_asymptote():
    t = np.linspace(0.0, BASELINE.horizon, 81)
    p = asymptotic_slope(t, BASELINE)
    np.testing.assert_allclose(tail_action(t, BASELINE), np.clip((p - 0.32) / 2.08, 0, 1))
    np.testing.assert_allclose(tail_action(t, BASELINE), greedy_action(p, 0.0, BASELINE))


def test_closed_form_without_control_dependent_volatility():
    """With sigma1 = 0 and affine f, g the solution is v = p(t) x + c(t), a* = clip(p(t) / 2)."""
    params = ModelParams(sigma1=0.0, running_tanh=0.0, terminal_tanh=0.0)
    dt = 0.005
    t, x, v, a = solve_hjb(params, dt=dt, x_max=8.0, x_out=2.0)

    def exact_action(s):
        return np.clip(asymptotic_slope(s, params) / (2 * AI_ACTION_COST), 0, params.action_max)

    def rate(s):  # running reward along the optimal control, without the x-dependent part
        b = exact_action(s)
        p = asymptotic_slope(s, params)
        sigma2 = params.sigma0**2
        return (
            b * p - AI_ACTION_COST * b * b - params.ai_fixed_cost - params.qv_penalty / 2 * sigma2
        )

    exact_a = exact_action(t)[:, None]
    intercept = np.array([quad(rate, s, params.horizon)[0] for s in t])
    exact_v = asymptotic_slope(t, params)[:, None] * x + intercept[:, None]
    # the implicit Euler error of p is about (dt / 2) delta^2 |g_lin - f_lin / delta| T e^(-delta T)
    # = 1.2e-4 at t = 0 (6e-5 in a*); v's error is of that size times |x| <= 2 plus the intercept's
    assert np.abs(a - exact_a).max() < 1e-4
    assert np.abs(v - exact_v).max() < 2e-3
    # the discrete slope follows the implicit Euler recursion exactly, at every node
    slope = np.empty(round(params.horizon / dt) + 1)
    slope[-1] = params.terminal_linear
    for n in range(len(slope) - 2, -1, -1):
        slope[n] = (slope[n + 1] + dt * params.running_linear) / (1 + params.delta * dt)
    discrete_a = np.clip(slope[::2] / (2 * AI_ACTION_COST), 0, params.action_max)
    assert np.abs(a - discrete_a[:, None]).max() < 1e-9


def test_cache_round_trip(recommender, cache_dir):
    assert not recommender.loaded_from_cache
    assert recommender.cache_path.parent == cache_dir and recommender.cache_path.is_file()
    start = time.perf_counter()
    again = NominalRecommender(cache_dir=cache_dir)
    elapsed = time.perf_counter() - start
    assert again.loaded_from_cache and elapsed < 1.0
    for name in ("t_grid", "x_grid", "table", "values"):
        assert torch.equal(getattr(again, name), getattr(recommender, name))
    x = torch.linspace(-15.0, 15.0, 101, dtype=torch.float64)
    assert torch.equal(again.action(3.3, x), recommender.action(3.3, x))


def test_cache_key_and_location(tmp_path, monkeypatch):
    monkeypatch.setenv("OVERSIGHT_RL_CACHE", str(tmp_path / "root"))
    assert default_cache_dir() == tmp_path / "root" / "recommender"
    coarse = {"dx": 0.05, "dt": 0.05, "dt_table": 0.1, "x_max": 8.0, "x_table": 2.0}
    first = NominalRecommender(**coarse)
    assert first.cache_path.parent == default_cache_dir() and first.cache_path.is_file()
    other = NominalRecommender(ModelParams(ai_fixed_cost=2.0), **coarse)
    finer = NominalRecommender(**{**coarse, "dt": 0.025})
    assert len({first.cache_path, other.cache_path, finer.cache_path}) == 3
    assert not (other.loaded_from_cache or finer.loaded_from_cache)
    # the fixed cost shifts v but not a*; both come back from the cache unchanged
    assert torch.allclose(other.table, first.table, atol=1e-12)
    assert NominalRecommender(ModelParams(ai_fixed_cost=2.0), **coarse).loaded_from_cache
    uncached = NominalRecommender(use_cache=False, **coarse)
    assert uncached.cache_path is None and not uncached.loaded_from_cache
    assert torch.equal(uncached.table, first.table)


def test_action_on_tensors(recommender):
    t_grid, x_grid, table = recommender.t_grid, recommender.x_grid, recommender.table
    dt, dx = (t_grid[1] - t_grid[0]).item(), (x_grid[1] - x_grid[0]).item()
    rng = np.random.default_rng(2)
    i = torch.from_numpy(rng.integers(0, len(t_grid) - 1, (3, 4096)))
    j = torch.from_numpy(rng.integers(0, len(x_grid) - 1, (3, 4096)))

    # exact at the nodes, bilinear in between
    a = recommender.action(t_grid[i], x_grid[j])
    assert a.shape == (3, 4096) and a.dtype == torch.float64
    torch.testing.assert_close(a, table[i, j], rtol=0, atol=1e-12)
    mid = recommender.action(t_grid[i] + dt / 2, x_grid[j] + dx / 2)
    corners = (table[i, j] + table[i + 1, j] + table[i, j + 1] + table[i + 1, j + 1]) / 4
    torch.testing.assert_close(mid, corners, rtol=0, atol=1e-12)
    a32 = recommender.action(t_grid[i].float(), x_grid[j].float())
    assert a32.dtype == torch.float32
    torch.testing.assert_close(a32, table[i, j].float(), rtol=0, atol=1e-5)
    torch.testing.assert_close(
        recommender.value(t_grid[i], x_grid[j]), recommender.values[i, j], rtol=0, atol=1e-10
    )

    # a scalar or a broadcastable t; the tail outside |x| <= 12; t clamped to [0, T]
    x = torch.tensor([-100.0, -12.5, -12.0, 0.0, 12.0, 12.01, 50.0], dtype=torch.float32)
    t = torch.tensor([[0.0], [2.5], [8.0]], dtype=torch.float32)
    a = recommender.action(t, x)
    assert a.shape == (3, 7) and a.dtype == torch.float32
    outside = x.abs() > 12.0
    torch.testing.assert_close(a[:, outside], tail_action(t, BASELINE).expand(3, 7)[:, outside])
    torch.testing.assert_close(a[:, ~outside], a[:, ~outside].clamp(0, 1))
    torch.testing.assert_close(recommender.action(-1.0, x), recommender.action(0.0, x))
    torch.testing.assert_close(recommender.action(9.0, x), recommender.action(8.0, x))
    assert recommender.action(0.0, torch.zeros(())).shape == ()

    # the value extends along the asymptotic slope outside the table
    far = recommender.value(2.0, torch.tensor([13.0], dtype=torch.float64))
    edge = recommender.value(2.0, torch.tensor([12.0], dtype=torch.float64))
    torch.testing.assert_close(far - edge, asymptotic_slope(torch.tensor([2.0]), BASELINE).double())
