"""The exact power-law world (``ModelParams.kernel="power_law"``, docs/model.md "The exact
power-law world"): the mixture world unchanged, the intensity by its definition, mean counts
against the renewal equation discretised as the simulator is, the shared noise of the two
worlds, the history capacity and bad input. The compiled interval's power law is checked
against the eager one in test_compiled_microstep.py."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from helpers import assert_mean_close

from oversight_rl.physics.configurations import configuration_label
from oversight_rl.physics.kernel import fit_kernel
from oversight_rl.physics.params import ModelParams
from oversight_rl.physics.regimes import AI, HUMAN
from oversight_rl.physics.simulator import SimState, Simulator

POWER_LAW = ModelParams(kernel="power_law")


def _random_episode(sim: Simulator, n: int, decisions: int = 80, seed: int = 7):
    """``decisions`` intervals (to t = 4) of ``n`` paths (half AI, half Human starts) under
    random controls with switching; returns the final state and the outcomes."""
    regime = torch.tensor([AI, HUMAN]).repeat(n // 2)
    state = sim.initial_state(torch.arange(n), regime, seed=seed)
    g = torch.Generator().manual_seed(3)
    high = torch.tensor([1.0, 1.0, 4.0], dtype=sim.dtype)
    outcomes = []
    for _ in range(decisions):
        action = torch.rand(n, 3, generator=g, dtype=torch.float64).to(sim.dtype) * high
        state, outcome = sim.advance(state, action)
        outcomes.append(outcome)
    return state, outcomes


def test_the_mixture_world_is_what_it_was(make_env):
    """kernel="mixture" (the default) is the simulator as it was before the power law was
    added: numbers pinned from the previous commit (766e4af) on a fixed seed, 64 paths under
    random controls with switching, float64. Counts and switches exactly; the sums to 1e-12
    relative (vectorised exp and log may round differently on another CPU; on the machine that
    pinned them they agree bit for bit)."""
    env = make_env(ModelParams(kernel="mixture"), batch_size=64, initial_regime="split", seed=7)
    env.reset()
    state, g = env.state, torch.Generator().manual_seed(3)
    high = torch.tensor([1.0, 1.0, 4.0], dtype=torch.float64)
    objective, switches = torch.zeros(64, dtype=torch.float64), 0
    for _ in range(160):
        action = torch.rand(64, 3, generator=g, dtype=torch.float64) * high
        state, o = env.sim.advance(state, action)
        objective += o.reward
        switches += int(o.switches.sum())
    assert state.counts.sum(0).tolist() == [226.0, 167.0] and switches == 1076
    assert not state.invalid.any() and state.history.shape == (64, 2, 0)
    pinned = (-7056.095454168746, 85.05223025758713, 205.81874518833598)
    got = (objective.sum().item(), state.x.sum().item(), state.qv.sum().item())
    np.testing.assert_allclose(got, pinned, rtol=1e-12, atol=0)


def test_intensity_is_the_exact_sum_over_every_past_incident(recommender):
    """At every interval end to t = 4 the reported intensity is ``mu + (1 - e_bar) A H`` with
    ``H^j = sum over all past type-j incidents of (1 + rho (t - tau))^(-beta)``, recomputed
    from the reported incident ages alone (float64, to rounding). The mixture's intensity
    differs from this sum by far more than the tolerance (the check has teeth)."""
    n, e = 64, 0.3
    worlds = {}
    for kernel in ("power_law", "mixture"):
        p = dataclasses.replace(POWER_LAW, kernel=kernel)
        sim = Simulator(p, recommender, dtype=torch.float64)
        regime = torch.tensor([AI, HUMAN]).repeat(n // 2)
        state = sim.initial_state(torch.arange(n), regime, seed=4)
        action = torch.tensor([0.5, e, 0.0], dtype=torch.float64).expand(n, 3)
        times = [[] for _ in range(2)]  # per channel: [n, S] incident times of each interval
        keep = torch.tensor([1 - e, 1 - p.ai_effort], dtype=torch.float64)[regime]  # HUMAN = 0
        errors = []
        for k in range(80):
            state, o = sim.advance(state, action)
            end = (k + 1) * p.decision_interval
            for j in range(2):
                times[j].append(torch.where(o.incident_mask[:, j], end - o.incident_ages[:, j],
                                            -torch.inf))
            h = torch.stack([((1 + p.kernel_rho * (end - torch.cat(t, 1)))
                              ** -p.kernel_beta).sum(1) for t in times])  # [2, n]
            expected = torch.as_tensor(p.baseline)[:, None] + keep * (
                torch.as_tensor(p.excitation_matrix) @ h)
            errors.append((o.intensity - expected.T).abs().max().item())
        assert not state.invalid.any() and state.counts.sum() > n
        worlds[kernel] = max(errors)
    assert worlds["power_law"] < 1e-12
    assert worlds["mixture"] > 1e-4


def power_law_tail(p: ModelParams):
    """``r -> int_r^inf (1 + rho r')^(-beta) dr'``."""
    return lambda r: (1 + p.kernel_rho * r) ** (1 - p.kernel_beta) / (
        p.kernel_rho * (p.kernel_beta - 1))


def mixture_tail(p: ModelParams):
    """``r -> int_r^inf sum_k w_k exp(-b_k r') dr'`` of the fitted mixture."""
    fit = fit_kernel(p)
    return lambda r: (fit.weights / fit.rates * np.exp(-np.outer(r, fit.rates))).sum(1)


def discrete_mean_counts(p: ModelParams, effort: float, steps: int, tail) -> np.ndarray:
    """E[N_t] after ``steps`` microsteps of the simulator's discretisation for the kernel whose
    tail integral is ``tail``: the intensity is frozen on each microstep and its incidents
    arrive uniformly inside it, so each adds to the excitation at a microstep start ``d`` steps
    later the mean of the kernel over the lags ``[(d-1) dt, d dt]``:
    E lambda_m = mu + (1 - e) A sum_{k < m} E lambda_k int_{(m-k-1) dt}^{(m-k) dt} phi."""
    lags = np.arange(steps + 1) * p.microstep
    weight = tail(lags[:-1]) - tail(lags[1:])  # weight[d - 1]: a lag of d microsteps
    excitation = (1 - effort) * p.excitation_matrix
    lam = np.zeros((steps, 2))
    for m in range(steps):
        lam[m] = p.baseline + excitation @ (weight[:m][::-1] @ lam[:m])
    return lam.sum(0) * p.microstep


@pytest.mark.parametrize("kernel", [
    {"excitation_scale": 1.5},  # branching ratio 0.75; the mixture agrees to its fit residual
    {"kernel_rho": 16.0, "excitation_scale": 12.0},  # 0.75; decay faster than any filter rate
])
def test_power_law_mean_counts_match_the_discretised_renewal_equation(recommender, kernel):
    """Human mode at constant effort, no switching, 2,048 paths to t = 4: E[N^S_t], E[N^A_t]
    of the power-law world against the bivariate renewal equation with the power-law kernel,
    discretised as the simulator is (4 standard errors). With the fast kernel the mixture's
    reference is more than 8 standard errors away (the check tells the kernels apart)."""
    n, effort, decisions = 2048, 0.3, 80
    p = dataclasses.replace(POWER_LAW, **kernel)
    sim = Simulator(p, recommender, dtype=torch.float64)
    state = sim.initial_state(torch.arange(n), torch.full((n,), HUMAN), seed=5)
    action = torch.tensor([0.5, effort, 0.0], dtype=torch.float64).expand(n, 3)
    for _ in range(decisions):
        state, _ = sim.advance(state, action)
    steps = decisions * p.microsteps_per_decision
    exact = discrete_mean_counts(p, effort, steps, power_law_tail(p))
    for j, name in enumerate("SA"):
        assert_mean_close(state.counts[:, j], exact[j], what=f"E[N^{name}_4]")
    assert not state.invalid.any()
    if p.kernel_rho > 2:
        total = state.counts.sum(-1)
        mixture = discrete_mean_counts(p, effort, steps, mixture_tail(p)).sum()
        assert mixture - exact.sum() > 8 * total.std().item() / n**0.5


def test_at_zero_coupling_the_two_worlds_are_one(recommender):
    """With A = 0 nothing excites: the two worlds draw from the same common-noise streams, so
    every path is the same bit for bit (state and outcomes, random controls with switching).
    At the baseline A they part (the comparison can fail)."""
    def run(kernel, scale):
        p = ModelParams(kernel=kernel, excitation_scale=scale)
        return _random_episode(Simulator(p, recommender, dtype=torch.float32), 64)

    for scale, same in ((0.0, True), (1.0, False)):
        (mix, mix_out), (law, law_out) = run("mixture", scale), run("power_law", scale)
        equal = [torch.equal(getattr(mix, f.name), getattr(law, f.name))
                 for f in dataclasses.fields(SimState) if f.name != "history"]
        equal += [torch.equal(a.reward_components, b.reward_components)
                  and torch.equal(a.intensity, b.intensity) for a, b in zip(mix_out, law_out)]
        assert all(equal) is same, f"A = {scale} A0"
        assert mix.counts.sum() > 100


def test_history_overflow_invalidates_the_path(recommender):
    """A path with more incidents in a channel than ``history_capacity`` is flagged invalid
    (never silently truncated); the others stay valid."""
    p = dataclasses.replace(POWER_LAW, history_capacity=3)
    state, _ = _random_episode(Simulator(p, recommender, dtype=torch.float32), 64)
    over = (state.counts > 3).any(-1)
    assert over.any() and (~over).any()
    assert torch.equal(state.invalid, over)


@pytest.mark.parametrize(("settings", "message"), [
    ({"kernel": "powerlaw"},
     r"ModelParams.kernel='powerlaw' is not supported; allowed: mixture, power_law"),
    ({"kernel": 1}, r"ModelParams.kernel=1 is not supported; allowed: mixture, power_law"),
    ({"history_capacity": 0},
     r"ModelParams.history_capacity=0 is out of range; allowed: integers >= 1"),
    ({"history_capacity": 2.5},
     r"ModelParams.history_capacity=2.5 is out of range; allowed: integers >= 1"),
])
def test_bad_kernel_settings_raise_naming_the_field(settings, message):
    with pytest.raises(ValueError, match=message):
        ModelParams(**settings)


def test_a_power_law_run_is_not_recorded_as_the_baseline():
    assert configuration_label(ModelParams()) == "baseline"
    assert configuration_label(ModelParams(kernel="power_law")) == "baseline, power_law kernel"
