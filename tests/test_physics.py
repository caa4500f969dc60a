"""Monte Carlo estimates of the simulator against exact moments (docs/model.md section 2 and 5).

Tolerances are Z_TEST Monte Carlo standard errors with fixed seeds; where the reference is the
continuous-time model, the O(dt) bias of frozen intensities is stated and added explicitly.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from helpers import Z_TEST, assert_mean_close, run_constant

from oversight_rl.physics.kernel import fit_kernel
from oversight_rl.physics.params import ModelParams
from oversight_rl.physics.regimes import HUMAN

N = 4096
QUIET = {"baseline_state": 0.0, "baseline_action": 0.0}  # no incidents at all


def test_ou_moments_without_incidents(make_env):
    """With no incidents X and R are OU processes: exact mean and variance at every epoch."""
    p = ModelParams(**QUIET)
    env = make_env(p, batch_size=N, initial_regime=HUMAN, seed=11)
    a, e = 0.6, 0.4
    state, _ = run_constant(env, a, e, 0.0, steps=40)
    t = 40 * p.decision_interval
    sigma2 = (p.sigma0 + p.sigma1 * a) ** 2 + p.gamma0**2
    mean_x = a / p.delta * (1 - math.exp(-p.delta * t))
    var_x = sigma2 * (1 - math.exp(-2 * p.delta * t)) / (2 * p.delta)
    assert_mean_close(state.x, mean_x, what="E[X_t]")
    # the sample variance of n Gaussians has standard error var * sqrt(2 / (n - 1))
    assert abs(state.x.var().item() - var_x) <= Z_TEST * var_x * math.sqrt(2 / (N - 1))
    theta = p.error_reversion
    s0 = p.error_vol_scale * p.error_vol_base
    var_r = s0**2 * (1 - math.exp(-2 * theta * t)) / (2 * theta)
    assert_mean_close(state.r, 0.0, what="E[R_t]")
    assert abs(state.r.var().item() - var_r) <= Z_TEST * var_r * math.sqrt(2 / (N - 1))
    assert state.counts.sum() == 0 and not state.invalid.any()
    # without jumps the realised QV is deterministic: (sigma(a)^2 + gamma0^2) t
    torch.testing.assert_close(state.qv, torch.full_like(state.qv, sigma2 * t))


def discrete_mean_counts(p: ModelParams, effort: float) -> np.ndarray:
    """E[N_T] of the simulator's exact discretisation: the intensity is frozen on each
    microstep and incidents arrive uniformly inside it, so the expected filters obey
    E Z_k(t+dt) = E Z_k(t) e^{-b_k dt} + E lambda(t) (1 - e^{-b_k dt}) / b_k."""
    fit, dt = fit_kernel(p), p.microstep
    rates, weights = fit.rates, fit.weights
    excitation = (1 - effort) * p.excitation_matrix
    z = np.zeros((2, len(rates)))
    total = np.zeros(2)
    for _ in range(p.microsteps_per_episode):
        lam = p.baseline + excitation @ (z @ weights)
        total += lam * dt
        z = z * np.exp(-rates * dt) + np.outer(lam, (1 - np.exp(-rates * dt)) / rates)
    return total


def continuous_mean_counts(p: ModelParams, effort: float, h: float = 0.002) -> np.ndarray:
    """E[N_T] from the renewal (Volterra) equation m(t) = mu + int_0^t (1-e) A phi_K(t-s) m(s) ds
    of the continuous-time model with the fitted kernel (trapezoidal rule on step h)."""
    fit = fit_kernel(p)
    steps = round(p.horizon / h)
    grid = np.arange(steps + 1) * h
    kernel = fit(grid)  # phi_K on the lags
    excitation = (1 - effort) * p.excitation_matrix
    m = np.zeros((steps + 1, 2))
    m[0] = p.baseline
    for i in range(1, steps + 1):
        lags = kernel[i:0:-1]  # phi(t_i - t_j), j = 0..i-1
        conv = h * (lags[:, None] * m[:i]).sum(0) - 0.5 * h * kernel[i] * m[0]
        # implicit trapezoid end point: the j = i term has weight h/2 phi(0)
        m[i] = np.linalg.solve(
            np.eye(2) - 0.5 * h * kernel[0] * excitation, p.baseline + excitation @ conv
        )
    return np.trapezoid(m, grid, axis=0)


def test_hawkes_mean_counts_match_renewal_equation(make_env):
    """Constant effort, Human mode, no switching: E[N^S_T], E[N^A_T] against the renewal
    equation, discretised exactly as the simulator (4 se), and the continuous-time one with
    the frozen-intensity bias stated."""
    p = ModelParams()
    effort = 0.3
    env = make_env(p, batch_size=N, initial_regime=HUMAN, seed=5)
    state, _ = run_constant(env, 0.5, effort, 0.0)
    exact = discrete_mean_counts(p, effort)
    for j, name in enumerate("SA"):
        assert_mean_close(state.counts[:, j], exact[j], what=f"E[N^{name}_T]")
    continuous = continuous_mean_counts(p, effort)
    bias = np.abs(exact - continuous) / continuous
    # freezing the intensity on a microstep loses about A phi(0) dt of self-excitation
    # (docs/model.md section 5: about half a percent in counts at baseline)
    assert (bias < 0.01).all(), f"discretisation bias {bias} larger than stated"
    assert not state.invalid.any()


def test_state_mark_qv_and_jump_penalty(make_env):
    """The jump part of [X]_T has mean E[(M^S)^2] E[N^S_T]; its penalty is (eta/2) of it."""
    p = ModelParams()
    env = make_env(p, batch_size=N, initial_regime=HUMAN, seed=9)
    _, outcomes = run_constant(env, 0.5, 0.5, 0.0)
    jump_penalty = torch.stack([o.reward_components[:, 7] for o in outcomes]).sum(0)
    jump_qv = -jump_penalty / (0.5 * p.qv_penalty)
    expected = p.state_mark_second_moment * discrete_mean_counts(p, 0.5)[0]
    assert_mean_close(jump_qv, expected, what="E[jump QV]")


def test_qv_accumulator_is_sum_of_parts_and_rewards_sum(make_env):
    """[X]_T equals its continuous plus jump parts; the components sum to the reward."""
    p = ModelParams()
    env = make_env(p, batch_size=256, initial_regime="split", seed=2)
    state, outcomes = run_constant(env, 0.4, 0.6, 1.5)
    comps = torch.stack([o.reward_components for o in outcomes])  # [K, n, 8]
    qv_parts = -(comps[..., 6] + comps[..., 7]).sum(0) / (0.5 * p.qv_penalty)
    torch.testing.assert_close(state.qv, qv_parts, rtol=1e-12, atol=1e-12)
    for o in outcomes:
        torch.testing.assert_close(o.reward, o.reward_components.sum(-1))
    # the terminal benefit is paid once, on the last decision, and equals g(X_T)
    assert (comps[:-1, :, 1] == 0).all()
    torch.testing.assert_close(comps[-1, :, 1], p.terminal_reward(state.x))


@pytest.mark.parametrize("nu", [0.5, 2.0])
def test_switching_rate_matches_nu(make_env, nu):
    """Candidates at rate 4 thinned with probability nu/4, at most one flip per microstep:
    each microstep flips with probability 1 - exp(-nu dt)."""
    p = ModelParams(**QUIET)
    env = make_env(p, batch_size=N, initial_regime="split", seed=3)
    _, outcomes = run_constant(env, 0.5, 0.5, nu)
    switches = torch.stack([o.switches for o in outcomes]).sum(0)
    expected = p.microsteps_per_episode * (1 - math.exp(-nu * p.microstep))
    assert_mean_close(switches, expected, what=f"E[switches], nu={nu}")


def test_human_time_and_cost_accounting(make_env):
    """Human time adds up to T minus AI time; the human cost is c_0 per unit of Human time."""
    p = ModelParams()
    env = make_env(p, batch_size=512, initial_regime="split", seed=4)
    a, e = 0.3, 0.7
    _, outcomes = run_constant(env, a, e, 1.0)
    human_time = torch.stack([o.human_time for o in outcomes]).sum(0)
    human_cost = torch.stack([o.reward_components[:, 2] for o in outcomes]).sum(0)
    c0 = p.human_fixed_cost + p.human_action_cost * a**2 + p.human_effort_cost * e**2
    torch.testing.assert_close(human_cost, -c0 * human_time)
    assert (human_time >= 0).all() and (human_time <= p.horizon + 1e-9).all()
    effort = torch.stack([o.human_effort for o in outcomes]).sum(0)
    torch.testing.assert_close(effort, e * human_time)


def test_simulators_share_their_start_up_tables(recommender):
    """The recommender's microstep lookup and the hashed counter tables are built once per
    process: a second simulator reuses them (same objects), another dtype builds its own."""
    from oversight_rl.physics.simulator import Simulator

    p = ModelParams()
    first, second = Simulator(p, recommender), Simulator(p, recommender)
    assert second.lookup is first.lookup
    assert second.noise.microstep_bits.equal(first.noise.microstep_bits)
    assert second.noise._candidate_table is first.noise._candidate_table
    double = Simulator(p, recommender, torch.float64)
    assert double.lookup is not first.lookup and double.lookup.pairs.dtype == torch.float64
    x = torch.linspace(-14.0, 14.0, 57, dtype=torch.float64)
    steps = torch.full_like(x, 37, dtype=torch.long)
    torch.testing.assert_close(
        double.recommendation(steps, x), recommender.action(steps * p.microstep, x).double()
    )
