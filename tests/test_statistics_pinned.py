"""Every interval and contrast the project reports, pinned by its definition (issue 33).

Each test checks a statistic against its formula on a hand case or an independent computation,
with the cases chosen so that the plausible wrong versions differ: the two-sided normal
quantile of the level (not the one-sided one), ends that a swap or a missing clamp would move,
a covariance checked as the inverse of the information (off-diagonal entries included), an
excitation matrix with ``A_SA != A_AS`` (a transpose shows), signs of paired differences
against the two policies' own per-path objectives, and ties on the edges of the load bins and
of the switch threshold.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from scipy import optimize, stats
from tensordict import TensorDict

from oversight_rl.analysis.maps import (
    NONE,
    DelegationMap,
    LoadStates,
    MapConfig,
    agreement,
    rule_summary,
)
from oversight_rl.analysis.shortfall import NEVER, LoadRecorder, Shortfall, shortfall
from oversight_rl.analysis.study import BASELINE, Job, Study, contrasts, seed_rows
from oversight_rl.calibration.bootstrap import p_values, studentized_interval
from oversight_rl.calibration.fit import BOUNDS, CalibrationConfig, calibrate, spectral_radius
from oversight_rl.calibration.goodness import time_rescaling
from oversight_rl.calibration.history import histories
from oversight_rl.calibration.likelihood import PARAMETERS, LogLikelihood, MixtureKernel
from oversight_rl.calibration.profile import profile_interval
from oversight_rl.calibration.simulate import Schedule, simulate_log
from oversight_rl.envs.policy import Policy
from oversight_rl.evaluation.evaluator import paired_contrast
from oversight_rl.evaluation.stats import Z90, format_cell, mean_interval, ratio_interval
from oversight_rl.physics.kernel import fit_shape
from oversight_rl.physics.params import ModelParams
from oversight_rl.physics.regimes import AI, HUMAN

Z_90 = 1.6448536269514722  # Phi^-1(0.95): the two-sided 90% quantile (Phi^-1(0.9) = 1.2816)
CHI2_90 = 2.705543454095404  # the chi-square(1) 0.9 quantile = Z_90 ** 2
# an asymmetric excitation: A_SA (state incidents excited by action ones) != A_AS
ASYMMETRIC = ModelParams(excitation_sa=0.05, excitation_as=0.25)
THETA = np.array([0.5, 0.1, 0.7, 0.0, 0.3, 0.2, 1.3, 2.4])  # A_SA = 0, A_AS = 0.3


def test_the_two_sided_quantiles_are_the_levels():
    assert Z_90 == pytest.approx(stats.norm.ppf(0.95), rel=1e-15) and Z90 == Z_90
    assert CHI2_90 == pytest.approx(stats.chi2.ppf(0.9, 1), rel=1e-12)


# ---------------------------------------------------------------------------------- calibration
@pytest.fixture(scope="module")
def fitted():
    """A fit of 120 streams simulated at the asymmetric excitation (about 800 incidents)."""
    log, _ = simulate_log(ASYMMETRIC, Schedule(), streams=120, seed=3)
    fit = calibrate(log, ASYMMETRIC, CalibrationConfig(profile=[]))
    ll = LogLikelihood(histories(log, ASYMMETRIC.filter_rates, ASYMMETRIC.ai_effort),
                       MixtureKernel(ASYMMETRIC))
    assert fit.converged and fit.at_bound == [], fit.warnings
    return fit, ll


def _information(ll: LogLikelihood, x: np.ndarray, h: float = 1e-5) -> np.ndarray:
    """``-d^2 log L`` by central differences of the autograd gradient (not autograd's Hessian)."""
    def grad(y):
        theta = torch.tensor(y, dtype=torch.float64, requires_grad=True)
        return torch.autograd.grad(ll(theta), theta)[0].numpy()

    rows = []
    for i in range(len(x)):
        step = h * max(1.0, abs(x[i]))
        up, down = x.copy(), x.copy()
        up[i] += step
        down[i] -= step
        rows.append(-(grad(up) - grad(down)) / (2 * step))
    info = np.array(rows)
    return (info + info.T) / 2


def test_the_covariance_is_the_inverse_information_off_its_diagonal_too(fitted):
    fit, ll = fitted
    info = _information(ll, fit.vector())
    np.testing.assert_allclose(fit.covariance @ info, np.eye(8), atol=2e-4)
    correlation = fit.covariance / np.sqrt(np.outer(np.diag(fit.covariance),
                                                    np.diag(fit.covariance)))
    assert np.abs(correlation - np.eye(8)).max() > 0.3  # the off-diagonal entries matter here
    np.testing.assert_allclose(fit.covariance, fit.covariance.T, rtol=1e-10, atol=0)


def test_wald_intervals_are_the_estimate_plus_minus_the_two_sided_quantile(fitted):
    fit, _ = fitted
    clamped = 0
    for i, name in enumerate(PARAMETERS):
        e = fit.estimates[name]
        assert e.se == pytest.approx(math.sqrt(fit.covariance[i, i]), rel=1e-12)
        lower = BOUNDS[name][0]
        assert e.low == pytest.approx(max(e.value - Z_90 * e.se, lower), rel=1e-12, abs=1e-15)
        assert e.high == pytest.approx(e.value + Z_90 * e.se, rel=1e-12)
        clamped += e.value - Z_90 * e.se < lower
    assert 0 < clamped < 8  # both kinds of lower end are exercised
    a = fit.vector()[2:6]
    assert abs(a[1] - a[2]) > 0.1  # the fit's A is asymmetric as the truth is


def _power_law(x: np.ndarray) -> float:
    return float(np.abs(np.linalg.eigvals(x[2:6].reshape(2, 2))).max() / (x[6] * (x[7] - 1)))


def _mixture(x: np.ndarray) -> float:
    fit = fit_shape(ASYMMETRIC, x[6], x[7])
    radius = np.abs(np.linalg.eigvals(x[2:6].reshape(2, 2))).max()
    return float(radius * np.sum(fit.weights / fit.rates))


@pytest.mark.parametrize(("name", "ratio"), [("power_law", _power_law), ("mixture", _mixture)])
def test_branching_ratio_intervals_are_the_delta_method_on_the_full_covariance(fitted, name,
                                                                               ratio):
    fit, _ = fitted
    x = fit.vector()
    b = fit.branching[name]
    assert b.value == pytest.approx(ratio(x), rel=1e-9)
    grad = np.array([(ratio(x + h) - ratio(x - h)) / (2 * 1e-6)
                     for h in 1e-6 * np.eye(8)])
    se = math.sqrt(grad @ fit.covariance @ grad)
    assert b.se == pytest.approx(se, rel=1e-4)
    diagonal = math.sqrt(grad**2 @ np.diag(fit.covariance))
    assert abs(diagonal - se) > 0.05 * se  # the covariances change it
    # the delta method on the log scale (a ratio is positive): value * exp(-+ z se / value),
    # asymmetric about the value (the upper end farther), never below 0
    spread = math.exp(Z_90 * b.se / b.value)
    assert b.low == pytest.approx(b.value / spread, rel=1e-12)
    assert b.high == pytest.approx(b.value * spread, rel=1e-12)
    assert b.high - b.value > b.value - b.low > 0


def test_the_spectral_radius_of_an_asymmetric_matrix():
    a = torch.tensor([[0.4, 0.1], [0.3, 0.2]], dtype=torch.float64)  # eigenvalues 0.5 and 0.1
    assert float(spectral_radius(a)) == pytest.approx(0.5, rel=1e-14)
    assert float(spectral_radius(a.T)) == pytest.approx(0.5, rel=1e-14)
    b = torch.tensor([[0.1, 0.6], [0.05, 0.3]], dtype=torch.float64)
    assert float(spectral_radius(b)) == pytest.approx(max(abs(np.linalg.eigvals(b.numpy()))))


def _random_log(seed: int):
    from test_calibration import _random_log as make

    return make(seed, streams=8)


def _compensator(stream, t: float, i: int, theta: np.ndarray, params: ModelParams) -> float:
    """``Lambda^i(t) = mu_i t + sum_{u < t} A_{i, j(u)} int_u^t (1 - e_bar) sum_k w_k
    exp(-beta_k (s - u)) ds`` by the direct sum over the earlier incidents and effort pieces."""
    fit = fit_shape(params, theta[6], theta[7])
    a = theta[2:6].reshape(2, 2)
    keep = 1.0 - stream.effective_effort(params.ai_effort)
    ends = np.append(stream.starts[1:], stream.horizon)
    total = theta[i] * t
    for u, j in zip(stream.times, stream.types):
        for lo, hi, k in zip(stream.starts, ends, keep):
            lo, hi = max(lo, u), min(hi, t)
            if hi > lo:
                total += k * a[i, j] * fit.weights @ (
                    (np.exp(-fit.rates * (lo - u)) - np.exp(-fit.rates * (hi - u))) / fit.rates)
    return total


def test_time_rescaling_at_an_asymmetric_excitation_is_the_direct_compensator():
    """The rescaled gaps of each type (streams laid end to end) and their KS test, from the
    compensators by the direct double sum at ``A_SA = 0 != A_AS = 0.3``."""
    log, params = _random_log(3), ModelParams()
    ll = LogLikelihood(histories(log, params.filter_rates, params.ai_effort), MixtureKernel(params))
    tests, uniforms = time_rescaling(ll, torch.tensor(THETA, dtype=torch.float64))
    for i, name in enumerate(("state", "action")):
        offset, rescaled = 0.0, []
        for s in log.streams:
            rescaled += [offset + _compensator(s, t, i, THETA, params)
                         for t, kind in zip(s.times, s.types) if kind == i]
            offset += _compensator(s, s.horizon, i, THETA, params)
        u = 1.0 - np.exp(-np.diff(rescaled, prepend=0.0))
        np.testing.assert_allclose(uniforms[name], u, rtol=1e-10, atol=1e-12)
        ks = stats.kstest(u, "uniform")
        assert tests[name]["ks"] == pytest.approx(ks.statistic, rel=1e-10)
        assert tests[name]["p_value"] == pytest.approx(ks.pvalue, rel=1e-8)
        assert tests[name]["gaps"] == len(u) > 10


def test_the_bootstrap_t_interval_takes_the_kth_order_statistics_crosswise():
    """``[value - t_(B+1-k) se, value - t_(k) se]``: a skewed set of ``t_b`` makes the two ends
    of unequal width, and k = 2 for B = 39 at 90%."""
    value, se = 10.0, 2.0
    t = np.array([-3.0, -1.5] + [0.0] * 35 + [0.5, 4.0])  # B = 39: k = floor(40 * 0.05) = 2
    ses = np.linspace(0.5, 1.5, 39)
    values = value + t * ses
    order = np.random.default_rng(0).permutation(39)
    low, high = studentized_interval(value, se, values[order], ses[order], 0.9)
    assert low == pytest.approx(value - 0.5 * se, rel=1e-12)  # second largest t
    assert high == pytest.approx(value + 1.5 * se, rel=1e-12)  # second smallest t
    # B = 19 at 90%: k = 1, the extremes; fits without a standard error are left out
    low, high = studentized_interval(value, se, np.append(values[:19], [0.0, 1.0]),
                                     np.append(ses[:19], [np.nan, 0.0]), 0.9)
    assert (low, high) == pytest.approx((value - 0.0 * se, value + 3.0 * se))
    assert np.isnan(studentized_interval(value, math.nan, values, ses, 0.9)).all()


def test_the_bootstrap_p_value_counts_ties_as_extreme():
    observed = {"state": 0.2, "action": 0.5}
    simulated = [{"state": s, "action": a} for s, a in ((0.1, 0.6), (0.2, 0.1), (0.3, 0.2))]
    assert p_values(observed, simulated) == {"state": 0.75, "action": 0.5}


def _maximiser(loglik, dim: int):
    """``(start, bounds) -> (max log L, argmax)`` of ``loglik`` under ``bounds``."""
    def maximise(start, bounds):
        res = optimize.minimize(lambda x: -loglik(x), start, method="L-BFGS-B", bounds=bounds,
                                options={"ftol": 1e-15, "gtol": 1e-12})
        return -res.fun, res.x
    return maximise


def test_the_profile_interval_of_a_correlated_gaussian_uses_the_marginal_variance():
    """log L = -(x - m)' S^-1 (x - m) / 2: the profile of x_0 has variance S_00 (not 1 /
    (S^-1)_00, what conditioning on x_1 gives), so its 90% interval is m_0 +- Z_90 sqrt(S_00)."""
    m = np.array([1.0, -2.0])
    cov = np.array([[4.0, 1.8], [1.8, 1.0]])
    prec = np.linalg.inv(cov)

    def loglik(x):
        d = x - m
        return -0.5 * d @ prec @ d

    bounds = [(None, None), (None, None)]
    low, high = profile_interval(_maximiser(loglik, 2), m, 0.0, 0, bounds, 2.0, 0.9)
    assert low == pytest.approx(1.0 - Z_90 * 2.0, abs=0.01 * 2.0)
    assert high == pytest.approx(1.0 + Z_90 * 2.0, abs=0.01 * 2.0)


def test_the_profile_interval_of_a_poisson_rate_is_asymmetric_and_stops_at_its_bound():
    """log L(lambda) = n log lambda - lambda T, n = 4, T = 2: the ends solve
    2 (log L(2) - log L(lambda)) = chi2_0.9; the right end is further out than the left. A
    bound inside the interval ends it there."""
    n, t = 4, 2.0

    def loglik(x):
        return n * math.log(x[0]) - x[0] * t

    top, excess = loglik([2.0]), lambda v: 2 * (loglik([2.0]) - loglik([v])) - CHI2_90
    left, right = optimize.brentq(excess, 1e-6, 2.0), optimize.brentq(excess, 2.0, 20.0)
    assert 2.0 - left < right - 2.0
    se = 1.0  # sqrt(n) / T
    low, high = profile_interval(_maximiser(loglik, 1), np.array([2.0]), top, 0,
                                 [(1e-9, None)], se, 0.9)
    assert low == pytest.approx(left, abs=0.01 * se) and high == pytest.approx(right, abs=0.01)
    low, high = profile_interval(_maximiser(loglik, 1), np.array([2.0]), top, 0,
                                 [(1.5, 3.0)], se, 0.9)
    assert (low, high) == (1.5, 3.0)


# ---------------------------------------------------------------------------------- contrasts
def _records(objective, invalid=None) -> dict:
    objective = torch.tensor(objective, dtype=torch.float64)
    invalid = torch.zeros(len(objective), dtype=torch.bool) if invalid is None else \
        torch.tensor(invalid)
    return {"objective": objective, "invalid": invalid}


def test_the_evaluators_paired_contrast_is_first_minus_second_on_paths_valid_in_both():
    first = {"ai_start": _records([1.0, 5.0, 2.0, 9.0, 4.0], [False, False, True, False, False])}
    second = {"ai_start": _records([0.0, 2.0, 0.0, 3.0, 8.0], [False, False, False, True, False])}
    out = paired_contrast(first, second)["ai_start"]
    d = np.array([1.0, 3.0, -4.0])  # paths 0, 1, 4
    se = d.std(ddof=1) / math.sqrt(3)
    assert out["mean"] == pytest.approx(d.mean())
    assert (out["ci_low"], out["ci_high"]) == pytest.approx((d.mean() - Z_90 * se,
                                                             d.mean() + Z_90 * se))


def test_the_normal_and_ratio_intervals_by_hand():
    out = mean_interval(torch.tensor([2.0, 4.0, 9.0]))
    se = math.sqrt(13.0) / math.sqrt(3)  # sample variance (9 + 1 + 16) / 2 = 13
    assert (out["mean"], out["se"]) == pytest.approx((5.0, se))
    assert (out["ci_low"], out["ci_high"]) == pytest.approx((5.0 - Z_90 * se, 5.0 + Z_90 * se))
    assert format_cell(out, 2) == f"5.00 [{5 - Z_90 * se:.2f}, {5 + Z_90 * se:.2f}]"
    # the pooled ratio sum E / sum T = 6 / 8, psi = (E - 0.75 T) / mean(T)
    e = torch.tensor([1.0, 3.0, 2.0, 0.0], dtype=torch.float64)
    t = torch.tensor([2.0, 2.0, 4.0, 0.0], dtype=torch.float64)
    psi = (e - 0.75 * t) / 2.0  # (-0.5, 1.5, -1, 0) over mean(T) = 2
    out = ratio_interval(e, t)
    assert out["mean"] == 0.75
    assert out["se"] == pytest.approx(psi.std().item() / 2.0, rel=1e-12)
    assert out["ci_high"] == pytest.approx(0.75 + Z_90 * out["se"])


# ------------------------------------------------------------------------------ maps, shortfall
def _load_states(levels) -> LoadStates:
    k = len(levels)
    intensity = torch.tensor([[0.5 * v, 0.5 * v] for v in levels], dtype=torch.float64)
    return LoadStates(torch.zeros(k, 2, 1), torch.zeros(k, 2, 1, dtype=torch.bool),
                      torch.zeros(k, 2, 1), torch.zeros(0, dtype=torch.long), intensity,
                      torch.zeros(k))


def test_load_bins_have_their_edges_at_the_midpoints_ties_going_down():
    states = _load_states([1.0, 2.0, 4.0])  # edges 1.5 and 3
    x = torch.tensor([0.0, 1.0, 1.5, 1.5 + 1e-12, 2.9, 3.0, 3.0 + 1e-12, 100.0],
                     dtype=torch.float64)
    assert states.bins(x).tolist() == [0, 0, 0, 1, 1, 1, 2, 2]


def _map(ai_nu, human_nu, threshold_horizon: float = 1.0) -> DelegationMap:
    """A map of one time and one quality with the given switch rates per load."""
    k = len(ai_nu)
    controls = torch.zeros(1, 2, k, 1, 3, dtype=torch.float64)
    controls[0, AI, :, 0, 2] = torch.tensor(ai_nu, dtype=torch.float64)
    controls[0, HUMAN, :, 0, 2] = torch.tensor(human_nu, dtype=torch.float64)
    config = MapConfig(qualities=[0.0], loads=k - 1, times=[4.0],
                       switch_horizon=threshold_horizon)
    return DelegationMap("m", config, _load_states(range(1, k + 1)), controls)


def test_take_back_is_the_smallest_and_hand_back_the_largest_likely_load():
    ln2 = math.log(2.0)
    # AI: likely at k = 2 and 4 (k = 1 sits exactly on the threshold: not likely);
    # Human: likely at k = 0 and 3 (not 4: on the threshold)
    dmap = _map([0.0, ln2, 1.0, 0.1, 3.0], [2.0, 0.0, 0.5, 0.7, ln2])
    rule = dmap.rule()
    assert rule["take_back"].tolist() == [[2]] and rule["hand_back"].tolist() == [[3]]
    never = _map([0.0] * 5, [0.0] * 5)
    assert never.rule()["take_back"].tolist() == [[NONE]]
    assert never.rule()["hand_back"].tolist() == [[NONE]]
    summary = rule_summary(never)  # beyond the grid: take-back counts as loads + 1 = 5
    assert summary == {"take_back_mean": 5.0, "take_back_none": 1.0, "hand_back_mean": -1.0,
                       "hand_back_none": 1.0}
    shares = agreement(dmap, never)
    assert shares["take_back"] == 0.0 and shares["hand_back"] == 0.0
    assert shares["switch_decision"] == pytest.approx(6 / 10)  # 4 of 10 cells likely in dmap


def _decision(t: float, n: int) -> TensorDict:
    return TensorDict({"t": torch.full((n, 1), t), "regime": torch.ones(n, 1, dtype=torch.long)},
                      batch_size=[n])


class _Switch(Policy):
    """A policy whose switch rates are set per call (its ``nu`` list)."""

    def __init__(self, name: str | None = None):
        self.name, self.nu = name, None

    def __call__(self, td):
        nu = torch.tensor(self.nu, dtype=torch.float64)
        return td.set("action", torch.stack([0 * nu, 0 * nu, nu], -1))


def test_the_recorder_keeps_the_largest_disagreement_load_and_when_it_first_came():
    """Three paths over four decisions; the recorded load is the bin, the time that of the
    *first* disagreement at the largest load (a later one at the same load does not move it)."""
    policy, reference = _Switch(), _Switch()
    recorder = LoadRecorder(policy, reference, SimpleNamespace(ages=torch.zeros(5)), None, 0.5)
    script = [  # (t, load bins, policy nu, reference nu)
        (0.0, [1, 2, 0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]),  # path 0 disagrees at k = 1
        (0.05, [3, 2, 4], [1.0, 0.0, 1.0], [0.0, 1.0, 1.0]),  # 0 at 3, 1 at 2
        (0.1, [3, 1, 4], [0.0, 0.0, 0.0], [1.0, 1.0, 0.0]),  # 0 at 3 again, 1 at 1 (lower)
        (0.15, [2, 2, 4], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]),  # 0 at 2 (lower)
    ]
    for t, k, mine, theirs in script:
        recorder.load = lambda td, k=k: torch.tensor(k)
        policy.nu, reference.nu = mine, theirs
        recorder(_decision(t, 3))
    assert recorder.worst_load.tolist() == [3, 2, NEVER]
    assert recorder.worst_time[:2].tolist() == pytest.approx([0.05, 0.05])
    assert math.isnan(recorder.worst_time[2])
    assert int(recorder.disagreements.sum()) == 6 and int(recorder.decisions.sum()) == 12


def test_shortfall_rows_by_hand():
    difference = torch.tensor([1.0, -2.0, 3.0, 0.5, -1.0, 4.0], dtype=torch.float64)
    worst = torch.tensor([NEVER, 0, 2, 2, NEVER, 2])
    s = Shortfall("ai_start", difference, worst, torch.zeros(6),
                  torch.zeros(2, 3, dtype=torch.long), torch.zeros(2, 3, dtype=torch.long), 0)
    rows = {r["disagreement_k"]: r for r in s.rows()}
    assert list(rows) == ["all", "never", 0, 1, 2]
    assert rows["all"]["mean_difference"] == pytest.approx(5.5 / 6)
    assert rows["never"]["paths"] == 2 and rows["never"]["share"] == pytest.approx(1 / 3)
    assert rows["never"]["mean_difference"] == 0.0
    assert rows[0]["paths"] == 1 and math.isnan(rows[0]["ci_low"])  # one path: no interval
    assert rows[1]["paths"] == 0 and math.isnan(rows[1]["mean_difference"])
    three = mean_interval(torch.tensor([3.0, 0.5, 4.0]))
    assert rows[2]["mean_difference"] == pytest.approx(7.5 / 3)
    assert (rows[2]["ci_low"], rows[2]["ci_high"]) == (three["ci_low"], three["ci_high"])
    assert rows[2]["contribution"] == pytest.approx(7.5 / 6)
    assert rows[0]["contribution"] == pytest.approx(-2.0 / 6)
    assert sum(r["contribution"] for k, r in rows.items() if k != "all") == \
        pytest.approx(rows["all"]["mean_difference"])


class _Evaluator:
    """Per-path objectives by policy name, for :func:`shortfall`; marks the recorder's worst
    loads as a run of the recorder would."""

    starts = ("ai_start",)

    def __init__(self, objectives, invalid, worst):
        self.objectives, self.invalid, self.worst = objectives, invalid, worst

    def run(self, policy, starts):
        name = policy.name
        if isinstance(policy, LoadRecorder):
            policy.worst_load = torch.tensor(self.worst)
            policy.worst_time = torch.zeros(len(self.worst), dtype=torch.float64)
        return {starts[0]: _records(self.objectives[name], self.invalid[name])}


def test_shortfall_is_policy_minus_reference_on_paths_valid_under_both():
    evaluator = _Evaluator({"mine": [-10.0, -4.0, -7.0, -1.0], "oracle": [-8.0, -5.0, -2.0, 0.0]},
                           {"mine": [False, False, True, False],
                            "oracle": [False, False, False, True]}, [2, NEVER, 1, 0])
    _, _, out = shortfall(evaluator, _Switch("mine"), _Switch("oracle"),
                          SimpleNamespace(ages=torch.zeros(3)), None, 0.5)
    s = out["ai_start"]
    assert s.difference.tolist() == [-2.0, 1.0]  # the policy lost 2 on path 0, gained 1 on 1
    assert s.worst_load.tolist() == [2, NEVER] and s.invalid == 2


# ---------------------------------------------------------------------------------- study
def _job(name: str, configuration: str, seed: int, objective: float, paths=None) -> Job:
    summary = {"ai_start": {"objective": {"mean": objective}, "human_time_pct": {"mean": 1.0}}}
    job = Job(name, None, configuration=configuration, seed=seed, eval_seed=1, summary=summary)
    if paths is not None:
        records = {"ai_start": {"objective": torch.tensor(paths, dtype=torch.float64),
                                "invalid": torch.zeros(len(paths), dtype=torch.bool)}}
        for key in ("human_time", "switches", "incidents", "terminal_quality"):
            records["ai_start"][key] = torch.zeros(len(paths), dtype=torch.float64)
        records["ai_start"]["burst"] = torch.zeros(len(paths), dtype=torch.bool)
        job.records = lambda: records
    return job


def test_the_study_pairs_with_the_same_seeds_baseline_and_takes_the_first_repeat():
    jobs = [_job("0_base_s1", BASELINE, 1, -10.0, [1.0, 2.0, 4.0]),
            _job("1_base_s2", BASELINE, 2, -20.0, [0.0, 0.0, 0.0]),
            _job("2_base_s2_again", BASELINE, 2, -99.0, [5.0, 5.0, 5.0]),
            _job("3_exc_s2", "excitation_1.5", 2, -30.0, [3.0, 1.0, 2.0]),
            _job("4_exc_s9", "excitation_1.5", 9, -40.0, [2.0, 2.0, 2.0])]
    study = Study(None, jobs, [], [], [])
    rows = {r["job"].name: r for r in contrasts(study)}
    assert rows["3_exc_s2"]["base"].name == "1_base_s2"  # the same seed, its first job
    assert rows["4_exc_s9"]["base"].name == "0_base_s1"  # no seed 9: the first baseline
    d = rows["3_exc_s2"]["starts"]["ai_start"]["objective"]
    assert d["mean"] == pytest.approx(2.0)  # job minus baseline: (3 + 1 + 2) / 3 - 0
    assert rows["4_exc_s9"]["starts"]["ai_start"]["objective"]["mean"] == pytest.approx(-1 / 3)
    between = {r["measure"]: r for r in seed_rows(study) if r["configuration"] == BASELINE}
    assert between["objective"]["evaluations"] == {1: {"mean": -10.0}, 2: {"mean": -20.0}}
    assert between["objective"]["between"]["mean"] == pytest.approx(-15.0)
