"""Every term of the model pinned against the spec's own numbers (MODEL.md sections 2, 3, 5).

The other physics tests run with quiet parameters (L = 0) or compare with the code's own
constants, so a wrong coefficient can cancel out of both sides. Here every expected value is
written from the spec as a literal (0.20 per switch, 0.30 / 2 nu^2, 3.25 + 0.75 a^2 + 1.25 e^2,
1.5 + a_hat^2, 0.1 x + 0.05 tanh(x - 1), 25 (sigma^2 + gamma^2), gamma(L) = 0.1 + 1.1 L/(1 + L),
s(L) = 0.0125 + 0.0775 L/(0.75 + L), jump decay e^{-0.18 age} and e^{-2 age}, ...); only state
the test tracks itself (X, R, the regime, the incident ages and the fitted kernel weights, whose
fit has its own tests) is read from the simulator.

Exact terms are compared to float64 rounding (rtol 1e-10 or tighter), statistical ones within
Z_TEST standard errors with fixed seeds.
"""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch
from helpers import Z_TEST, assert_mean_close, constant_action

from oversight_rl.envs import TurbulentOversightEnv
from oversight_rl.physics.kernel import fit_kernel
from oversight_rl.physics.params import REWARD_COMPONENTS, ModelParams
from oversight_rl.physics.recommender import NominalRecommender
from oversight_rl.physics.regimes import HUMAN

F64 = torch.float64
QUIET = {"baseline_state": 0.0, "baseline_action": 0.0}  # lambda = 0 while Z = 0: no incidents
ONE_MICROSTEP = {"decision_interval": 0.01, "microstep": 0.01}  # every step is one microstep
RTOL, ATOL = 1e-10, 1e-13  # float64 formulas: agreement to rounding on every x86-64 CPU
COMPONENT = {name: i for i, name in enumerate(REWARD_COMPONENTS)}


# ---------------------------------------------------------------- the spec's formulas, by hand
def f_spec(x):
    """Running reward f(x) = 0.1 x + 0.05 tanh(x - 1)."""
    return 0.1 * x + 0.05 * torch.tanh(x - 1.0)


def g_spec(x):
    """Terminal reward g(x) = 1.2 x + 0.6 tanh(x - 1)."""
    return 1.2 * x + 0.6 * torch.tanh(x - 1.0)


def sigma_spec(alpha):
    """Project volatility sigma(a) = 0.16 + 0.04 a."""
    return 0.16 + 0.04 * alpha


def gamma_spec(big_l):
    """Turbulence volatility gamma(L) = 0.1 + 1.1 L / (1 + L)."""
    return 0.1 + 1.1 * big_l / (1.0 + big_l)


def s_spec(big_l):
    """Recommendation-error volatility s(L) = 0.0125 + 0.0775 L / (0.75 + L)."""
    return 0.0125 + 0.0775 * big_l / (0.75 + big_l)


def intensity_spec(h, effort):
    """lambda^i = mu_i + (1 - e_bar) sum_j A_ij H^j with mu = (0.35, 0.25), A = [[.4,.1],[.1,.4]];
    ``h`` is ``[n, 2]`` (H^S, H^A), ``effort`` the effective effort ``[n]``."""
    keep = 1.0 - effort
    lam_s = 0.35 + keep * (0.4 * h[:, 0] + 0.1 * h[:, 1])
    lam_a = 0.25 + keep * (0.1 * h[:, 0] + 0.4 * h[:, 1])
    return torch.stack([lam_s, lam_a], dim=-1)


def close(actual, expected, what, rtol=RTOL, atol=ATOL):
    torch.testing.assert_close(
        actual, expected, rtol=rtol, atol=atol, msg=lambda m: f"{what}: {m}"
    )


def filter_rates_and_weights(env):
    """The rates beta_k = k / 4 (spec literal) and fitted weights of the filters the simulator
    state carries (all 20, or only the active ones with non-zero weight)."""
    fit = env.sim.kernel
    k_state = env.state.z.shape[-1]
    index = torch.arange(20) if k_state == 20 else torch.as_tensor(fit.active)
    assert len(index) == k_state
    rates = (index + 1).to(F64) / 4.0
    weights = torch.as_tensor(fit.weights, dtype=F64)[index]
    return rates, weights


# ---------------------------------------------------------------- 1. exact cost accounting
def run_microsteps(env, action, steps, start=None):
    """Advance ``steps`` steps of one microstep each from ``start`` (a fresh reset if None);
    returns the states before every step, the final state and the outcomes, each field stacked
    over the steps ``[steps, n, ...]``."""
    if start is None:
        env.reset()
        start = env.state
    states, outcomes = [start], []
    for _ in range(steps):
        state, outcome = env.sim.advance(states[-1], action)
        states.append(state)
        outcomes.append(outcome)

    def stack(items, name):
        return torch.stack([getattr(item, name) for item in items])

    state_names = ("x", "r", "recommendation", "regime", "qv", "microstep", "counts", "invalid")
    before = {name: stack(states[:-1], name) for name in state_names}
    outcome_names = ("reward_components", "human_time", "switches")
    return before, states[-1], {name: stack(outcomes, name) for name in outcome_names}


def test_every_reward_component_per_microstep_matches_spec_literals(make_env, recommender):
    """Quiet incidents, split start, constant (a, e, nu) with switching, one microstep per step:
    each of the eight components of every path and microstep against the spec's formula, and
    the episode totals against the per-path formulas (fees 0.20 per switch, 0.15 nu^2 T, ...)."""
    # r0 = 0.9 puts the raw AI recommendation above 1 for t < ~0.3 (a_hat clipped to 1), then
    # it relaxes into (0, 1): both branches of the clip and a_hat^2 != a_hat are exercised
    p = ModelParams(**QUIET, **ONE_MICROSTEP, r0=0.9)
    n, a, e, nu, dt = 64, 0.6, 0.4, 1.5, 0.01
    env = make_env(p, batch_size=n, initial_regime="split", seed=21)
    steps = 800  # T = 8 in microsteps of 0.01
    before, final, out = run_microsteps(env, constant_action(n, a, e, nu), steps)
    # index [k, p] below: microstep k (starting at t = k dt), path p

    k = torch.arange(steps)
    assert (before["microstep"] == k[:, None]).all()
    t = (k.to(F64) * dt)[:, None].expand(steps, n)
    x, r = before["x"], before["r"]
    a_star = recommender.action(t, x)
    close(before["recommendation"], a_star + r, "raw recommendation a*(t, X) + R")
    a_hat = (a_star + r).clamp(0.0, 1.0)  # recomputed at every microstep start
    human = before["regime"] == HUMAN
    regime_after = torch.cat([before["regime"][1:], final.regime[None]])
    flipped = (regime_after != before["regime"]).to(F64)  # a flip takes effect at the end
    alpha = torch.where(human, torch.full_like(a_hat, a), a_hat)
    close(out["switches"], flipped, "switches = realised regime flips", atol=0, rtol=0)
    close(out["human_time"], dt * human.to(F64), "Human time")
    zero = torch.zeros_like(x)
    last = k[:, None] == steps - 1
    expected = torch.stack(
        [
            f_spec(x) * dt,  # f at the microstep start
            torch.where(last, g_spec(final.x)[None], zero),  # g(X_T) once, on the last step
            torch.where(human, -(3.25 + 0.75 * a**2 + 1.25 * e**2) * dt, zero),
            torch.where(human, zero, -(1.5 + a_hat**2) * dt),
            torch.full_like(zero, -(0.30 / 2) * nu**2 * dt),
            -0.20 * flipped,
            -25.0 * (sigma_spec(alpha) ** 2 + 0.1**2) * dt,  # L = 0: gamma(0) = 0.1
            zero,  # no incidents
        ],
        dim=-1,
    )
    comps = out["reward_components"]
    for name, i in COMPONENT.items():
        close(comps[..., i], expected[..., i], f"{name} [microstep, path]")
    qv_after = torch.cat([before["qv"][1:], final.qv[None]])
    close(qv_after - before["qv"], (sigma_spec(alpha) ** 2 + 0.01) * dt, "QV increments")

    # the set-up really exercises what it pins
    ai_actions = a_hat[~human]
    assert (ai_actions == 1.0).sum() > 50, "no clipped AI action"
    assert ((ai_actions > 0.05) & (ai_actions < 0.95)).sum() > 1000, "no interior AI action"
    switches, human_time, totals = flipped.sum(0), out["human_time"].sum(0), comps.sum(0)
    assert switches.min() >= 1 and switches.sum() > 10 * n
    assert (human_time > 0).all() and (human_time < 8.0).all()
    assert not final.invalid.any() and (final.counts == 0).all()

    # episode totals per path
    close(totals[:, COMPONENT["switch_fees"]], -0.20 * switches, "total switch fees")
    close(totals[:, COMPONENT["switching_rate_cost"]],
          torch.full((n,), -(0.30 / 2) * nu**2 * 8.0, dtype=F64), "total switching-rate cost")
    close(totals[:, COMPONENT["human_cost"]],
          -(3.25 + 0.75 * a**2 + 1.25 * e**2) * human_time, "total Human cost")
    close(totals[:, COMPONENT["terminal_benefit"]], g_spec(final.x), "terminal benefit")


def test_default_decision_interval_sums_the_same_microstep_terms(make_env, recommender):
    """With the default five microsteps per decision the interval components are the sums of
    the microstep components above (same seed: the common random numbers depend only on the
    seed, the path and the microstep, docs/model.md section 5), so the default protocol is
    pinned too. Both runs start at t = 6 from the same state (X = 0, R = 0.9) to keep the test
    short; the last 40 decisions include the terminal one."""
    n, a, e, nu, first = 32, 0.6, 0.4, 1.5, 600
    envs = {
        name: make_env(ModelParams(**QUIET, **extra), batch_size=n, initial_regime="split",
                       seed=22)
        for name, extra in (("fine", ONE_MICROSTEP), ("coarse", {}))
    }
    starts = {}
    for name, env in envs.items():
        env.reset()
        fresh = env.state
        r = torch.full((n,), 0.9, dtype=F64)
        starts[name] = dataclasses.replace(
            fresh, r=r, microstep=torch.full_like(fresh.microstep, first),
            recommendation=recommender.action(first * 0.01, fresh.x) + r,
        )
    action = constant_action(n, a, e, nu)
    fine_before, fine_final, fine_out = run_microsteps(
        envs["fine"], action, 800 - first, start=starts["fine"]
    )
    epochs = (800 - first) // 5
    state, xs, outcomes = starts["coarse"], [], []
    for _ in range(epochs):
        state, outcome = envs["coarse"].sim.advance(state, action)
        xs.append(state.x)
        outcomes.append(outcome)
    # [epoch, path]: the fine run's state at every fifth microstep and its sums over five
    fine_x = torch.cat([fine_before["x"][5::5], fine_final.x[None]])
    close(torch.stack(xs), fine_x, "X at the epochs", rtol=1e-9, atol=1e-12)
    assert torch.equal(state.regime, fine_final.regime)
    comps = torch.stack([o.reward_components for o in outcomes])
    summed = fine_out["reward_components"].view(epochs, 5, n, 8).sum(1)
    close(comps, summed, "interval components [epoch, path, component]", rtol=1e-9, atol=1e-12)
    human_time = torch.stack([o.human_time for o in outcomes])
    switches = torch.stack([o.switches for o in outcomes])
    close(human_time, fine_out["human_time"].view(epochs, 5, n).sum(1), "Human time")
    # spec literals on the intervals themselves
    close(comps[..., COMPONENT["switch_fees"]], -0.20 * switches, "switch fees")
    close(comps[..., COMPONENT["switching_rate_cost"]],
          torch.full((epochs, n), -0.15 * nu**2 * 0.05, dtype=F64), "switching-rate cost")
    close(comps[..., COMPONENT["human_cost"]],
          -(3.25 + 0.75 * a**2 + 1.25 * e**2) * human_time, "Human cost")
    close(comps[-1, :, COMPONENT["terminal_benefit"]], g_spec(state.x), "terminal g(X_T)")
    assert (comps[:-1, :, COMPONENT["terminal_benefit"]] == 0).all()
    assert switches.sum() > 2 * n and ((human_time > 0) & (human_time < 0.05)).any()
    assert (state.microstep == 800).all()


# ---------------------------------------------------------------- 2. spec constants
SPEC_TABLE = {
    "horizon": 8.0,
    "decision_interval": 0.05,
    "microstep": 0.01,
    "x0": 0.0,
    "r0": 0.0,
    "action_max": 1.0,
    "effort_max": 1.0,
    "switch_rate_max": 4.0,
    "ai_effort": 0.01,
    "delta": 0.18,
    "sigma0": 0.16,
    "sigma1": 0.04,
    "gamma0": 0.1,
    "gamma1": 1.1,
    "running_linear": 0.1,
    "running_tanh": 0.05,
    "terminal_linear": 1.2,
    "terminal_tanh": 0.6,
    "tanh_center": 1.0,
    "human_fixed_cost": 3.25,
    "human_action_cost": 0.75,
    "human_effort_cost": 1.25,
    "ai_fixed_cost": 1.5,
    "qv_penalty": 50.0,
    "switch_rate_cost": 0.30,
    "switch_fee": 0.20,
    "baseline_state": 0.35,
    "baseline_action": 0.25,
    "excitation_ss": 0.4,
    "excitation_sa": 0.1,
    "excitation_as": 0.1,
    "excitation_aa": 0.4,
    "kernel_rho": 2.0,
    "kernel_beta": 1.5,
    "state_mark_low": 0.10,
    "state_mark_high": 0.45,
    "action_mark_low": 0.35,
    "action_mark_high": 0.85,
    "error_reversion": 2.0,
    "error_vol_scale": 2.0,
    "error_vol_base": 0.0125,
    "error_vol_gain": 0.0775,
    "error_vol_half": 0.75,
    "n_filters": 20,
    "filter_rate_step": 0.25,
    "incident_thinning_bound": 32.0,
    "switch_thinning_bound": 4.0,
    "candidate_capacity": 10,
    "excitation_scale": 1.0,
    "human_cost_scale": 1.0,
    "switch_fee_scale": 1.0,
}


@pytest.mark.parametrize("name", sorted(SPEC_TABLE))
def test_default_parameters_are_the_spec_table(name):
    """ModelParams() holds the numbers of the spec's parameter table (section 3)."""
    assert getattr(ModelParams(), name) == pytest.approx(SPEC_TABLE[name], rel=1e-15, abs=0)


def test_derived_constants_and_reward_functions_by_hand():
    p = ModelParams()
    assert (p.decisions_per_episode, p.microsteps_per_decision, p.microsteps_per_episode) == (
        160, 5, 800
    )
    assert p.excitation_matrix.tolist() == [[0.4, 0.1], [0.1, 0.4]]
    assert p.baseline.tolist() == [0.35, 0.25]
    assert p.filter_rates.tolist() == pytest.approx([k / 4 for k in range(1, 21)], rel=1e-15)
    assert p.human_fixed_cost_scaled == 3.25 and p.switch_fee_scaled == 0.20
    # E[(M^S)^2] for U[0.10, 0.45]: (0.01 + 0.045 + 0.2025) / 3 = 0.0858333...
    assert p.state_mark_second_moment == pytest.approx(0.08583333333333333, rel=1e-14)
    # f(x) = 0.1 x + 0.05 tanh(x - 1), g(x) = 1.2 x + 0.6 tanh(x - 1)
    f_by_hand = {
        1.0: 0.1,
        0.0: -0.05 * 0.7615941559557649,  # tanh(1)
        2.5: 0.25 + 0.05 * 0.9051482536448664,  # tanh(1.5)
        -1.0: -0.1 - 0.05 * 0.9640275800758169,  # tanh(2)
    }
    g_by_hand = {
        1.0: 1.2,
        0.0: -0.6 * 0.7615941559557649,
        2.5: 3.0 + 0.6 * 0.9051482536448664,
        -1.0: -1.2 - 0.6 * 0.9640275800758169,
    }
    for x, value in f_by_hand.items():
        assert p.running_reward(x) == pytest.approx(value, rel=1e-13, abs=1e-15), f"f({x})"
        assert p.running_reward(torch.tensor([x], dtype=F64)).item() == pytest.approx(
            value, rel=1e-13, abs=1e-15
        )
    for x, value in g_by_hand.items():
        assert p.terminal_reward(x) == pytest.approx(value, rel=1e-13, abs=1e-15), f"g({x})"
    # the hand helpers of this file at chosen points (used by the simulator checks below)
    def at(value):
        return torch.tensor(value, dtype=F64)

    assert gamma_spec(at(1.0)).item() == pytest.approx(0.65, rel=1e-15)  # 0.1 + 0.55
    assert gamma_spec(at(3.0)).item() == pytest.approx(0.925, rel=1e-15)  # 0.1 + 0.825
    assert s_spec(at(0.75)).item() == pytest.approx(0.05125, rel=1e-14)  # 0.0125 + 0.03875
    assert s_spec(at(2.25)).item() == pytest.approx(0.070625, rel=1e-14)  # 0.0125 + 0.058125
    assert sigma_spec(0.5) == pytest.approx(0.18, rel=1e-15)
    assert REWARD_COMPONENTS == (
        "running_benefit", "terminal_benefit", "human_cost", "ai_cost",
        "switching_rate_cost", "switch_fees", "qv_continuous_penalty", "qv_jump_penalty",
    )  # fmt: skip


def test_kernel_fit_has_the_spec_sparsity():
    """K = 20 rates k/4; the default fit has exactly five non-zero weights, at rates 0.25, 1,
    1.25, 2 and 5, i.e. ten active filter coordinates (docs/model.md section 2)."""
    fit = fit_kernel(ModelParams())
    assert fit.rates.tolist() == pytest.approx([k / 4 for k in range(1, 21)], rel=1e-15)
    assert fit.n_nonzero == 5
    assert fit.rates[fit.active].tolist() == pytest.approx([0.25, 1.0, 1.25, 2.0, 5.0])
    # the mixture approximates phi(r) = (1 + 2 r)^(-1.5): phi(0) = 1, phi(1.5) = 0.125
    assert fit(0.0) == pytest.approx(1.0, abs=0.01)
    assert fit(1.5) == pytest.approx(0.125, abs=0.01)


# ---------------------------------------------------------------- 3. jump effects
NO_BROWNIAN = {
    "sigma0": 0.0, "sigma1": 0.0, "gamma0": 0.0, "gamma1": 0.0,
    "error_vol_base": 0.0, "error_vol_gain": 0.0, "error_vol_scale": 0.0,
}  # fmt: skip
MARK_SHIFT = 0.1
SHIFTED_MARKS = {  # both mark ranges moved up by MARK_SHIFT: every mark moves by exactly that
    "state_mark_low": 0.10 + MARK_SHIFT, "state_mark_high": 0.45 + MARK_SHIFT,
    "action_mark_low": 0.35 + MARK_SHIFT, "action_mark_high": 0.85 + MARK_SHIFT,
}  # fmt: skip


def test_incident_jumps_move_x_and_r_by_the_decayed_mark():
    """No Brownian noise, Human mode, a = 0, x0 = r0 = 0: X and R move only by their OU decay
    and the incidents' marks decayed over the reported ages, M^S e^{-0.18 age} and
    M^A e^{-2 age}. The state mark is recovered from the jump QV penalty (25 (M^S)^2); both
    marks are also recovered exactly from a twin run whose mark ranges are shifted by 0.1 (same
    seed: same incidents, every mark larger by exactly 0.1, docs/model.md section 5's common
    noise)."""
    n, steps, e = 2048, 40, 0.5
    base = ModelParams(**NO_BROWNIAN)
    recommender = NominalRecommender(base)  # sigma = 0: the AI's own problem differs
    env = TurbulentOversightEnv(base, batch_size=n, initial_regime=HUMAN, seed=31, dtype=F64,
                                recommender=recommender)
    twin = TurbulentOversightEnv(dataclasses.replace(base, **SHIFTED_MARKS), batch_size=n,
                                 initial_regime=HUMAN, seed=31, dtype=F64,
                                 recommender=recommender)
    action = constant_action(n, 0.0, e, 0.0)
    env.reset()
    twin.reset()
    s1, s2 = env.state, twin.state
    x_decay, r_decay = math.exp(-0.18 * 0.05), math.exp(-2.0 * 0.05)
    marks_s, marks_a, singles_s, singles_a = [], [], 0, 0
    for k in range(steps):
        n1, o1 = env.sim.advance(s1, action)
        n2, o2 = twin.sim.advance(s2, action)
        assert torch.equal(o1.incident_mask, o2.incident_mask), "twin saw other incidents"
        close(o1.incident_ages, o2.incident_ages, "twin incident ages", rtol=0, atol=0)
        mask, ages = o1.incident_mask, o1.incident_ages
        comps = o1.reward_components
        close(comps[:, COMPONENT["qv_continuous_penalty"]], torch.zeros(n, dtype=F64),
              "continuous QV without Brownian noise")
        jump_qv = -comps[:, COMPONENT["qv_jump_penalty"]] / 25.0
        close(n1.qv - s1.qv, jump_qv, "QV increment = sum of (M^S)^2")
        close(n1.counts - s1.counts, mask.sum(-1).to(F64), "incident counts")

        for ch, (x_new, x_old, y_new, y_old, decay, rate, lo, hi) in enumerate(
            [
                (n1.x, s1.x, n2.x, s2.x, x_decay, 0.18, 0.10, 0.45),
                (n1.r, s1.r, n2.r, s2.r, r_decay, 2.0, 0.35, 0.85),
            ]
        ):
            jump1 = x_new - x_old * decay  # deterministic OU part removed (a = 0, no noise)
            jump2 = y_new - y_old * decay
            decayed = torch.where(mask[:, ch], torch.exp(-rate * ages[:, ch]), 0.0).sum(-1)
            # every path: the twin's extra 0.1 per incident, decayed over its age
            close(jump1 - jump2, MARK_SHIFT * decayed, f"channel {ch}: shifted-mark jumps",
                  rtol=1e-9, atol=1e-13)
            count = mask[:, ch].sum(-1)
            close(jump1[count == 0], torch.zeros_like(jump1[count == 0]),
                  f"channel {ch}: pure OU decay without incidents", atol=1e-14)
            one = count == 1
            age = ages[one, ch].sum(-1)  # the single incident's age
            mark = -jump1[one] / torch.exp(-rate * age)
            assert (mark >= lo - 1e-12).all() and (mark <= hi + 1e-12).all(), (
                f"channel {ch}: implied marks {mark.min():.6f}..{mark.max():.6f} not in "
                f"[{lo}, {hi}]"
            )
            close(-jump2[one] / torch.exp(-rate * age), mark + MARK_SHIFT,
                  f"channel {ch}: twin mark", rtol=1e-9, atol=1e-12)
            if ch == 0:
                # the jump QV penalty is 25 (M^S)^2: recover M^S and check X against it
                qv_mark = jump_qv[one].sqrt()
                close(x_new[one], x_old[one] * decay - qv_mark * torch.exp(-0.18 * age),
                      "X = OU part - M^S e^{-0.18 age}", rtol=1e-9, atol=1e-12)
                close(mark, qv_mark, "mark from the X jump vs from the jump QV", rtol=1e-9)
                close(jump_qv[count == 0], torch.zeros_like(jump_qv[count == 0]), "no QV")
                marks_s.append(mark)
                singles_s += int(one.sum())
            else:
                marks_a.append(mark)
                singles_a += int(one.sum())
        s1, s2 = n1, n2
    assert not s1.invalid.any()
    assert singles_s > 500 and singles_a > 500, (singles_s, singles_a)
    # the marks fill their ranges: U[0.10, 0.45] and U[0.35, 0.85]
    for marks, lo, hi in ((torch.cat(marks_s), 0.10, 0.45), (torch.cat(marks_a), 0.35, 0.85)):
        assert marks.min() < lo + 0.01 and marks.max() > hi - 0.01
        assert_mean_close(marks, (lo + hi) / 2, what=f"mean mark of U[{lo}, {hi}]")


# ---------------------------------------------------------------- 4. terms at L > 0
def preloaded(state, z0, r0=None):
    """A fresh state with the filters replaced by ``z0`` (and R by ``r0``); the noise key is
    the fresh state's, so two preloads of one fresh state see the same normals."""
    changes = {"z": z0.clone()}
    if r0 is not None:
        changes["r"] = r0
        changes["recommendation"] = state.recommendation - state.r + r0
    return dataclasses.replace(state, **changes)


def filter_pattern(k):
    """A non-uniform filter preload [2, k] (each filter and channel different)."""
    j = torch.arange(k, dtype=F64)
    return torch.stack([1.0 + 0.3 * j, 2.0 - 0.25 * j])


def test_intensity_and_continuous_qv_at_positive_l(make_env, recommender):
    """Preloaded filters (L from 0.6 to about 6), split regimes, one microstep: the intensity,
    the filters after one microstep and the continuous QV penalty
    -25 (sigma(alpha)^2 + gamma(L)^2) dt with L at the microstep start, by hand."""
    p = ModelParams(**ONE_MICROSTEP)
    n, a, e, r0 = 512, 0.7, 0.3, 0.2
    env = make_env(p, batch_size=n, initial_regime="split", seed=41)
    env.reset()
    rates, weights = filter_rates_and_weights(env)
    scale = torch.linspace(0.0, 5.0, n, dtype=F64)  # path p's filters: scale_p x pattern
    z0 = scale[:, None, None] * filter_pattern(len(rates))[None]
    state = preloaded(env.state, z0, r0=torch.full((n,), r0, dtype=F64))
    human = state.regime == HUMAN
    assert human.sum() == n // 2
    # e_bar = eps = 0.01 in AI mode (float64 tensors: a Python-scalar where() is float32)
    effort = torch.where(human, torch.full((n,), e, dtype=F64), torch.full((n,), 0.01, dtype=F64))
    lam0 = intensity_spec((z0 * weights).sum(-1), effort)
    big_l = lam0.sum(-1)
    assert big_l.min() == pytest.approx(0.6) and big_l.max() > 4.0

    new, outcome = env.sim.advance(state, constant_action(n, a, e, 0.0))
    a_hat = (recommender.action(0.0, state.x) + r0).clamp(0.0, 1.0)
    alpha = torch.where(human, torch.full_like(a_hat, a), a_hat)
    dt = 0.01
    close(outcome.reward_components[:, COMPONENT["qv_continuous_penalty"]],
          -25.0 * (sigma_spec(alpha) ** 2 + gamma_spec(big_l) ** 2) * dt,
          "continuous QV penalty at L > 0")
    # filters one microstep later: decay e^{-beta_k dt} plus e^{-beta_k age} per new incident
    ages, mask = outcome.incident_ages, outcome.incident_mask
    gains = torch.where(mask[..., None], torch.exp(-rates * ages[..., None]), 0.0).sum(2)
    z1 = z0 * torch.exp(-rates * dt) + gains
    close(new.z, z1, "filters after one microstep")
    assert mask.any(), "no incident in the batch: the gain term is not exercised"
    close(outcome.intensity, intensity_spec((z1 * weights).sum(-1), effort),
          "intensity at the interval end")
    assert not new.invalid.any()


def test_error_and_project_volatility_at_positive_l(make_env):
    """One microstep from one preloaded filter state (L1 = 2.24) and from empty filters
    (L0 = 0.6), Human mode, R0 = X0 = 0. Across paths without incidents:
    Var(dR) = (2 s(L))^2 (1 - e^{-4 dt}) / 4 and Var(dX) = (sigma(a)^2 + gamma(L)^2)
    (1 - e^{-0.36 dt}) / 0.36 within Z_TEST standard errors; the same seed gives the same normals,
    so the per-path ratios of the two runs are s(L1)/s(L0) and the ratio of the X volatilities
    exactly; and the mean incident counts are lambda dt."""
    p = ModelParams(**ONE_MICROSTEP)
    n, a, e, dt = 16384, 0.5, 0.3, 0.01
    action = constant_action(n, a, e, 0.0)
    env = make_env(p, batch_size=n, initial_regime=HUMAN, seed=43)
    env.reset()
    rates, weights = filter_rates_and_weights(env)
    z1 = (1.5 * filter_pattern(len(rates)))[None].expand(n, -1, -1)
    fresh, runs = env.state, {}
    for name, z in (("empty", torch.zeros_like(z1)), ("loaded", z1)):
        state = preloaded(fresh, z)
        new, outcome = env.sim.advance(state, action)
        assert not new.invalid.any()
        lam = intensity_spec((z * weights).sum(-1), torch.full((n,), e, dtype=F64))
        runs[name] = (new, outcome, lam[0], lam[0].sum().item())
    big_l = {name: run[3] for name, run in runs.items()}
    assert big_l["empty"] == pytest.approx(0.6) and 2.0 < big_l["loaded"] < 5.0

    drift = a * (1.0 - math.exp(-0.18 * dt)) / 0.18
    ratios = {}
    for name, (new, outcome, lam, L) in runs.items():
        counts = outcome.incident_mask.sum(-1).to(F64)  # [n, 2]
        for ch in range(2):
            assert_mean_close(counts[:, ch], lam[ch].item() * dt,
                              what=f"{name}: E[N] = lambda dt, channel {ch}")
        quiet_r = counts[:, 1] == 0
        quiet_x = counts[:, 0] == 0
        dr, dx = new.r[quiet_r], new.x[quiet_x] - drift
        var_r = (2.0 * s_spec(L)) ** 2 * (1.0 - math.exp(-4.0 * dt)) / 4.0
        var_x = (sigma_spec(a) ** 2 + gamma_spec(L) ** 2) * (1.0 - math.exp(-0.36 * dt)) / 0.36
        for what, sample, exact in (("dR", dr, var_r), ("dX", dx, var_x)):
            m = sample.numel()
            # the sample variance of m Gaussians has standard error var * sqrt(2 / (m - 1))
            se = exact * math.sqrt(2.0 / (m - 1))
            err = abs(sample.var().item() - exact)
            assert err <= Z_TEST * se, (
                f"{name} (L = {L:.4f}): Var({what}) {sample.var().item():.6e} vs "
                f"{exact:.6e} (|error| {err:.3g} > {Z_TEST} se {se:.3g})"
            )
        ratios[name] = (new.r, new.x - drift, quiet_r, quiet_x)
    r0_, x0_, qr0, qx0 = ratios["empty"]
    r1_, x1_, qr1, qx1 = ratios["loaded"]
    # compared as products, not ratios: a near-zero normal must not amplify rounding
    both = qr0 & qr1
    close(r1_[both], r0_[both] * (s_spec(big_l["loaded"]) / s_spec(big_l["empty"])),
          "same normals: R scales by s(L1) / s(L0)", rtol=1e-9, atol=1e-15)
    assert both.sum() > n * 0.9
    both = qx0 & qx1
    vol = {k: math.sqrt(sigma_spec(a) ** 2 + gamma_spec(v) ** 2) for k, v in big_l.items()}
    close(x1_[both], x0_[both] * (vol["loaded"] / vol["empty"]),
          "same normals: X scales by the ratio of the volatilities", rtol=1e-9, atol=1e-15)
    assert both.sum() > n * 0.9
