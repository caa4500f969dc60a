"""The calibration of the incident process (docs/calibration.md): the likelihood against a
direct O(n^2) sum, its gradient through the kernel's refit, the recovery of known parameters
from a log simulated by the project's simulator, the log format's errors, and the parameter
file's round trip into ``evaluate``."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from oversight_rl.calibration.bootstrap import Process, studentized_interval
from oversight_rl.calibration.fit import CalibrationConfig, calibrate
from oversight_rl.calibration.goodness import time_rescaling
from oversight_rl.calibration.history import histories
from oversight_rl.calibration.likelihood import PARAMETERS, LogLikelihood, MixtureKernel
from oversight_rl.calibration.log import IncidentLog, LogFormatError, Stream, read_log, write_log
from oversight_rl.calibration.report import table
from oversight_rl.calibration.simulate import Schedule, simulate_log
from oversight_rl.physics import AI, HUMAN, ModelParams
from oversight_rl.physics.kernel import fit_kernel, fit_shape

PARAMS = ModelParams()
TRUE = np.array([getattr(PARAMS, name) for name in PARAMETERS])
ENV = {**os.environ, "OMP_NUM_THREADS": "1"}
ENV.pop("HYDRA_FULL_ERROR", None)


def _random_log(seed: int, streams: int = 6) -> IncidentLog:
    """Incidents at random times (two of them tied), with Human, AI and effort pieces."""
    rng = np.random.default_rng(seed)
    out = []
    for s in range(streams):
        horizon = float(rng.uniform(3.0, 9.0))
        times = np.sort(rng.uniform(0.0, horizon, int(rng.integers(0, 18))))
        if len(times) > 3:
            times[2] = times[1]  # incidents at one time do not excite each other
        starts = np.sort(np.concatenate([[0.0], rng.uniform(0.0, horizon, 3)]))
        regimes = rng.integers(0, 2, len(starts))
        efforts = np.where(regimes == HUMAN, rng.uniform(0.0, 1.0, len(starts)), np.nan)
        out.append(Stream(f"s{s}", horizon, times, rng.integers(0, 2, len(times)),
                          np.full(len(times), np.nan), starts, regimes, efforts))
    return IncidentLog(tuple(out))


def _direct_log_likelihood(log: IncidentLog, theta: np.ndarray, params: ModelParams) -> float:
    """The log-likelihood by the direct double sum: each incident's intensity from every
    earlier incident, the compensator from every incident and every effort piece."""
    fit = fit_shape(params, theta[6], theta[7])
    mu, a = theta[:2], theta[2:6].reshape(2, 2)
    rates, w = fit.rates, fit.weights
    total = 0.0
    for s in log.streams:
        keep = 1.0 - s.effective_effort(params.ai_effort)
        ends = np.append(s.starts[1:], s.horizon)
        for t, i in zip(s.times, s.types):
            piece = np.searchsorted(s.starts, t, side="right") - 1
            excitation = sum(a[i, j] * w @ np.exp(-rates * (t - u))
                             for u, j in zip(s.times, s.types) if u < t)
            total += np.log(mu[i] + keep[piece] * excitation)
        total -= mu.sum() * s.horizon
        for u, j in zip(s.times, s.types):
            for lo, hi, k in zip(s.starts, ends, keep):
                lo = max(lo, u)
                if hi > lo:
                    integral = w @ ((np.exp(-rates * (lo - u)) - np.exp(-rates * (hi - u))) / rates)
                    total -= k * a[:, j].sum() * integral
    return total


def test_the_log_likelihood_is_the_direct_double_sum():
    log = _random_log(0)
    ll = LogLikelihood(histories(log, PARAMS.filter_rates, PARAMS.ai_effort), MixtureKernel(PARAMS))
    for theta in (TRUE, np.array([0.5, 0.1, 0.7, 0.0, 0.3, 0.2, 1.3, 2.4])):
        fast = float(ll(torch.tensor(theta, dtype=torch.float64)))
        assert fast == pytest.approx(_direct_log_likelihood(log, theta, PARAMS), rel=1e-12, abs=1e-10)


def test_the_kernel_weights_are_the_simulators_refit_and_their_gradient_is_its_derivative():
    kernel = MixtureKernel(PARAMS)
    w = kernel.weights(torch.tensor(2.0, dtype=torch.float64), torch.tensor(1.5, dtype=torch.float64))
    np.testing.assert_allclose(w.numpy(), fit_kernel(PARAMS).weights, atol=1e-9)
    log = _random_log(1, streams=12)
    ll = LogLikelihood(histories(log, PARAMS.filter_rates, PARAMS.ai_effort), kernel)
    theta = torch.tensor(TRUE, dtype=torch.float64, requires_grad=True)
    (grad,) = torch.autograd.grad(ll(theta), theta)
    for i in (6, 7):  # rho and beta: through the refit; central differences refit each time
        h = 1e-6
        up, down = TRUE.copy(), TRUE.copy()
        up[i] += h
        down[i] -= h
        numeric = (_direct_log_likelihood(log, up, PARAMS)
                   - _direct_log_likelihood(log, down, PARAMS)) / (2 * h)
        assert float(grad[i]) == pytest.approx(numeric, rel=1e-5, abs=1e-6)


def test_a_simulated_log_gives_back_its_parameters_within_their_standard_errors():
    log, invalid = simulate_log(PARAMS, Schedule(), streams=400, seed=11)
    assert invalid == 0
    fit = calibrate(log, PARAMS, CalibrationConfig(profile=[]))
    assert fit.converged, fit.warnings
    z = np.abs(fit.vector() - TRUE) / np.array([fit.estimates[p].se for p in PARAMETERS])
    free = [i for i, p in enumerate(PARAMETERS[:6]) if p not in fit.at_bound]
    assert len(free) >= 5 and (z[free] < 3.5).all(), dict(zip(PARAMETERS, z.round(2)))  # mu, A
    # the kernel shape alone is weakly identified at this size (rho and beta lie on a curved
    # ridge): its Wald z is no test; the mixture's branching ratio, which A and the shape
    # make, is well identified
    truth = PARAMS.excitation_radius * float(np.sum(fit_kernel(PARAMS).weights
                                                    / PARAMS.filter_rates))
    ratio = fit.branching["mixture"]
    assert abs(ratio.value - truth) < 3.5 * ratio.se, (ratio, truth)
    assert all(g["p_value"] > 0.001 for g in fit.goodness.values()), fit.goodness


def test_the_bootstrap_simulator_runs_the_likelihoods_intensity():
    """Ogata thinning on a record with Human, AI and effort pieces: at the true parameters the
    counts match their compensators (E N(T) = E Lambda(T), within 3 standard errors) and the
    rescaled gaps are uniform (KS with known parameters: an exact test)."""
    record = _random_log(5, streams=300)
    log = Process.of(PARAMS).simulate_log(record, np.random.default_rng(7))
    assert [s.horizon for s in log.streams] == [s.horizon for s in record.streams]
    ll = LogLikelihood(histories(log, PARAMS.filter_rates, PARAMS.ai_effort), MixtureKernel(PARAMS))
    theta = torch.tensor(TRUE, dtype=torch.float64)
    with torch.no_grad():
        residual = np.array([np.bincount(s.types, minlength=2) for s in log.streams]) - \
            ll.compensators_at_ends(theta).numpy()
    z = residual.mean(0) / (residual.std(0, ddof=1) / np.sqrt(len(residual)))
    assert (np.abs(z) < 3).all() and log.counts().min() > 500, (z, log.counts())
    tests, _ = time_rescaling(ll, theta)
    assert all(t["p_value"] > 0.01 for t in tests.values()), tests


def test_the_discretised_bootstrap_simulator_is_the_simulators_process():
    """On the record of a simulator log (excitation x1.5), the discretised Ogata-free simulation:
    its counts match the microstep likelihood's compensators at the true parameters, and its
    counts per type and half of the horizon match the project's simulator (two-sample z < 3)."""
    params = ModelParams(excitation_scale=1.5)
    record, _ = simulate_log(params, Schedule(), streams=1500, seed=4)
    log = Process.of(params).simulate_log(record, np.random.default_rng(5), microstep=0.01)
    ll = LogLikelihood(histories(log, params.filter_rates, params.ai_effort, 0.01),
                       MixtureKernel(params))
    truth = torch.tensor([getattr(params, n) for n in PARAMETERS[:2]]
                         + list(params.excitation_matrix.ravel())
                         + [params.kernel_rho, params.kernel_beta], dtype=torch.float64)
    with torch.no_grad():
        residual = np.array([np.bincount(s.types, minlength=2) for s in log.streams]) - \
            ll.compensators_at_ends(truth).numpy()
    z = residual.mean(0) / (residual.std(0, ddof=1) / np.sqrt(len(residual)))
    assert (np.abs(z) < 3).all(), z

    def halves(g: IncidentLog) -> np.ndarray:  # [streams, 4]: S and A counts in [0, 4), [4, 8)
        return np.array([[np.sum((s.types == k) & ((s.times >= 4) == late)) for k in (0, 1)
                          for late in (False, True)] for s in g.streams], dtype=float)

    ours, theirs = halves(log), halves(record)
    z = (ours.mean(0) - theirs.mean(0)) / np.sqrt(ours.var(0) / len(ours)
                                                  + theirs.var(0) / len(theirs))
    assert (np.abs(z) < 3).all(), z
    off_grid = dataclasses.replace(record.streams[0],
                                   starts=record.streams[0].starts + 0.003)
    with pytest.raises(ValueError, match="off the microstep grid"):
        Process.of(params).simulate_log(IncidentLog((off_grid,)), np.random.default_rng(0), 0.01)


def test_the_bootstrap_t_interval_covers_where_the_wald_interval_does_not():
    """The mean of 5 normal draws with the estimated sd: the bootstrap-t interval of a
    parametric bootstrap (199 draws) covers at its 90% (the t statistic is a pivot), where
    mean +- 1.645 se covers 82.5% (t with 4 degrees of freedom); 400 replications, MC se 0.015."""
    rng = np.random.default_rng(11)
    n, reps, draws, truth = 5, 400, 199, 3.0
    wald = boot = 0
    for _ in range(reps):
        x = truth + 2.0 * rng.standard_normal(n)
        mean, se = x.mean(), x.std(ddof=1) / np.sqrt(n)
        star = mean + x.std(ddof=1) * rng.standard_normal((draws, n))
        low, high = studentized_interval(mean, se, star.mean(1),
                                         star.std(1, ddof=1) / np.sqrt(n), 0.9)
        boot += low <= truth <= high
        wald += abs(mean - truth) <= 1.645 * se
    assert abs(boot / reps - 0.90) < 3 * 0.015, boot / reps
    assert abs(wald / reps - 0.825) < 3 * 0.019, wald / reps
    assert np.isnan(studentized_interval(0.0, 1.0, np.zeros(9), np.ones(9), 0.9)).all()


def test_the_bootstrap_p_values_and_intervals_come_with_the_fit_and_in_its_table(tmp_path):
    log, _ = simulate_log(PARAMS, Schedule(), streams=200, seed=2)
    fit = calibrate(log, PARAMS, CalibrationConfig(profile=[], bootstrap=19, bootstrap_seed=1))
    for g in fit.goodness.values():
        assert g["bootstrap_logs"] == 19 and 20 * g["bootstrap_p_value"] in range(1, 21)
    for name in ("baseline_state", "baseline_action"):  # 19 fits, k = 1: min and max of t_b
        e = fit.estimates[name]
        assert e.bootstrap_low < e.value < e.bootstrap_high, e
    assert "bootstrap p-value (19 logs)" in table(fit)
    assert "90% bootstrap-t interval (19 logs)" in table(fit)


def test_a_log_written_and_read_back_is_the_same_log(tmp_path):
    log = _random_log(2)
    back = read_log(write_log(tmp_path / "log.csv", log))
    for mine, theirs in zip(log.streams, back.streams):
        for field in ("horizon", "times", "types", "starts", "regimes"):
            np.testing.assert_array_equal(getattr(mine, field), getattr(theirs, field))
        np.testing.assert_array_equal(mine.efforts, theirs.efforts)  # NaN under the AI


GOOD = ["stream,record,time,type,mark,regime,effort",
        "p1,supervision,0,,,human,0.5",
        "p1,incident,0.7,S,0.2,,",
        "p1,supervision,2,,,ai,",
        "p1,incident,3.1,A,,,",
        "p1,end,8,,,,"]


@pytest.mark.parametrize("row, line, message", [
    (2, "p1,incident,3.5,S,,,", "row 4, column time: 2.0 is before the previous row's time 3.5"),
    (4, "p1,incident,8.5,S,,,", "row 7, column time: 8.5 is outside the horizon [0, 8.0] of stream 'p1'"),
    (2, "p1,incident,-1,S,,,", "row 3, column time: -1.0 is outside the horizon of stream 'p1'"),
    (2, "p1,incident,0.7,X,,,", "row 3, column type: 'X' is unknown; allowed: S, A"),
    (1, "p1,supervision,0,,,human,1.2", "row 2, column effort: 1.2 is out of range; allowed: [0, 1]"),
    (1, "p1,supervision,0,,,robot,", "row 2, column regime: 'robot' is unknown; allowed: human, ai"),
    (2, "p1,incident,abc,S,,,", "row 3, column time: 'abc' is not a finite number"),
    (1, "p1,incident,0,S,,,", "row 2, column record: stream 'p1' must open with a supervision row"),
])
def test_a_bad_line_is_refused_naming_its_row_and_column(tmp_path, row, line, message):
    lines = list(GOOD)
    lines[row] = line if row != 4 else lines[row]
    if row == 4:
        lines.insert(6, line)
    path = tmp_path / "log.csv"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(LogFormatError, match="row") as err:
        read_log(path)
    assert message in str(err.value), str(err.value)


def test_a_good_log_reads_into_its_streams(tmp_path):
    path = tmp_path / "log.csv"
    path.write_text("\n".join(GOOD) + "\n")
    (stream,) = read_log(path).streams
    assert stream.horizon == 8.0 and stream.times.tolist() == [0.7, 3.1]
    assert stream.types.tolist() == [0, 1] and stream.marks[0] == 0.2 and np.isnan(stream.marks[1])
    assert stream.regimes.tolist() == [HUMAN, AI] and stream.efforts[0] == 0.5
    np.testing.assert_allclose(stream.effective_effort(0.01), [0.5, 0.01])


def _run(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", *args], cwd=cwd, env=ENV, capture_output=True,
                          text=True, timeout=600, check=False)


def test_a_bad_log_is_one_error_line_and_leaves_no_run_folder(tmp_path):
    (tmp_path / "bad.csv").write_text("\n".join([*GOOD[:3], "p1,incident,0.5,S,,,"]) + "\n")
    done = _run(["oversight_rl.calibrate", "data=bad.csv"], tmp_path)
    assert done.returncode == 2, done.stderr[-2000:]
    lines = done.stderr.strip().splitlines()
    assert lines == [("error: bad.csv row 4, column time: 0.5 is before the previous row's "
                      "time 0.7: a stream's rows must be sorted by time")], done.stderr
    assert not (tmp_path / "outputs").exists()


def test_the_parameter_file_goes_into_evaluate_as_it_is(tmp_path):
    truth = ModelParams(excitation_scale=1.5)
    write_log(tmp_path / "log.csv", simulate_log(truth, Schedule(), streams=120, seed=5)[0])
    run = tmp_path / "cal"
    done = _run(["oversight_rl.calibrate", "data=log.csv", "calibration.profile=[]",
                 f"hydra.run.dir={run}"], tmp_path)
    assert done.returncode == 0, done.stderr[-2000:]
    summary = json.loads((run / "summary.json").read_text())
    assert summary["status"]["converged"] and (run / "figures" / "qq.png").is_file()
    fitted = {name: summary["estimates"][name]["value"] for name in PARAMETERS}
    done = _run(["oversight_rl.evaluate", "--config-dir", str(run / "conf"), "env=calibrated",
                 "policy=pure_ai", "eval.paths=8", "eval.progress=false",
                 f"hydra.run.dir={tmp_path / 'eval'}"], tmp_path)
    assert done.returncode == 0, done.stderr[-2000:]
    used = yaml.safe_load((tmp_path / "eval" / ".hydra" / "config.yaml").read_text())["env"]["params"]
    assert {name: used[name] for name in PARAMETERS} == fitted
    assert used["excitation_scale"] == 1.0  # the fitted A is the excitation itself
    assert json.loads((tmp_path / "eval" / "summary.json").read_text())["status"]["valid"]
