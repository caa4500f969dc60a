"""The calibration of the incident process (docs/calibration.md): the likelihood against a
direct O(n^2) sum, its gradient through the kernel's refit, the recovery of known parameters
from a log simulated by the project's simulator, the log format's errors, and the parameter
file's round trip into ``evaluate``."""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from oversight_rl.calibration import fit as fit_module
from oversight_rl.calibration.bootstrap import Process, studentized_interval
from oversight_rl.calibration.fit import (
    BOUNDS,
    BOX,
    CalibrationConfig,
    Interval,
    _branching_messages,
    calibrate,
    start_point,
)
from oversight_rl.calibration.goodness import time_rescaling
from oversight_rl.calibration.history import histories
from oversight_rl.calibration.likelihood import (
    PARAMETERS,
    LogLikelihood,
    MixtureKernel,
    branching_ratios,
    from_vector,
    model_of,
    to_vector,
    unpack,
)
from oversight_rl.calibration.log import IncidentLog, LogFormatError, Stream, read_log, write_log
from oversight_rl.calibration.report import PARAMS_FILE, json_numbers, summary, table, write_run
from oversight_rl.calibration.simulate import (
    EXAMPLE,
    EXAMPLE_SEED,
    EXAMPLE_STREAMS,
    Schedule,
    simulate_log,
)
from oversight_rl.common.files import write_json
from oversight_rl.evaluation.summary import read_summary
from oversight_rl.physics import AI, HUMAN, ModelParams
from oversight_rl.physics.kernel import fit_kernel, fit_shape

PARAMS = ModelParams()
TRUE = to_vector(PARAMS)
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
        assert fast == pytest.approx(
            _direct_log_likelihood(log, theta, PARAMS), rel=1e-12, abs=1e-10
        )


def test_the_kernel_weights_are_the_simulators_refit_and_their_gradient_is_its_derivative():
    kernel = MixtureKernel(PARAMS)
    w = kernel.weights(
        torch.tensor(2.0, dtype=torch.float64), torch.tensor(1.5, dtype=torch.float64)
    )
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
    truth = branching_ratios(PARAMS)["mixture"]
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
    truth = torch.tensor(to_vector(params), dtype=torch.float64)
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
    (4, "p1,incident,8.5,S,,,",
     "row 7, column time: 8.5 is outside the horizon [0, 8.0] of stream 'p1'"),
    (2, "p1,incident,-1,S,,,", "row 3, column time: -1.0 is outside the horizon of stream 'p1'"),
    (2, "p1,incident,0.7,X,,,", "row 3, column type: 'X' is unknown; allowed: S, A"),
    (1, "p1,supervision,0,,,human,1.2",
     "row 2, column effort: 1.2 is out of range; allowed: [0, 1]"),
    (1, "p1,supervision,0,,,robot,",
     "row 2, column regime: 'robot' is unknown; allowed: human, ai"),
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


def test_a_spreadsheets_byte_order_mark_is_read_and_other_encodings_are_named(tmp_path):
    text = "\n".join(GOOD) + "\n"
    bom = tmp_path / "bom.csv"
    bom.write_text("\ufeff" + text)
    assert read_log(bom).streams[0].times.tolist() == [0.7, 3.1]
    for name, data in (("binary.csv", bytes(range(256))), ("utf16.csv", text.encode("utf-16")),
                       ("latin1.csv", text.replace("p1", "proj\xe9t").encode("latin-1"))):
        (tmp_path / name).write_bytes(data)
        with pytest.raises(LogFormatError, match=f"{tmp_path / name}: not UTF-8 text"):
            read_log(tmp_path / name)
    long = tmp_path / "long.csv"
    long.write_text(text.replace("0.2", "0.2" + "0" * 200_000))
    with pytest.raises(LogFormatError, match=f"{long} row 3: field larger than field limit"):
        read_log(long)
    with pytest.raises(LogFormatError, match=f"{tmp_path} is a folder"):
        read_log(tmp_path)


def test_library_calls_with_arguments_of_the_wrong_type_name_them(tmp_path):
    log = tmp_path / "log.csv"
    log.write_text("\n".join(GOOD) + "\n")
    for call, named in ((lambda: read_log(None), "path=None (NoneType) is not a file name"),
                        (lambda: read_log(read_log(log)), "(IncidentLog) is not a file name"),
                        (lambda: calibrate(str(log)), "log= is a str; allowed: an IncidentLog"),
                        (lambda: calibrate(read_log(log), {"ai_effort": 0.1}),
                         "base= is a dict; allowed: a ModelParams"),
                        (lambda: calibrate(read_log(log), config={"level": 0.9}),
                         "config= is a dict; allowed: a CalibrationConfig"),
                        (lambda: write_log(tmp_path / "w.csv", "not a log"),
                         "log='not a log' (str) is not an IncidentLog"),
                        (lambda: simulate_log("baseline", Schedule(), 4, 0),
                         "params= is a str; allowed: a ModelParams")):
        with pytest.raises(TypeError, match=re.escape(named)):
            call()
    for streams in (0, 2.5):
        with pytest.raises(ValueError, match=f"streams={streams} is out of range"):
            simulate_log(ModelParams(), Schedule(), streams, 0)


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
    config = yaml.safe_load((tmp_path / "eval" / ".hydra" / "config.yaml").read_text())
    used = config["env"]["params"]
    assert {name: used[name] for name in PARAMETERS} == fitted
    assert used["excitation_scale"] == 1.0  # the fitted A is the excitation itself
    assert json.loads((tmp_path / "eval" / "summary.json").read_text())["status"]["valid"]


# ------------------------------------------------------------------ the parameter vector
def test_the_parameter_vector_is_named_in_one_place():
    p = ModelParams(excitation_scale=1.5, excitation_sa=0.2, kernel_rho=3.0)
    x = to_vector(p)
    values = from_vector(x)
    assert list(values) == list(PARAMETERS)
    assert values["excitation_sa"] == pytest.approx(0.3)  # the scaled matrix: 1.5 x 0.2
    assert values["excitation_as"] == pytest.approx(0.15) and values["kernel_rho"] == 3.0
    mu, a, rho, beta = unpack(torch.tensor(x))
    np.testing.assert_allclose(a.numpy(), p.excitation_matrix)
    np.testing.assert_allclose(mu.numpy(), p.baseline)
    assert (float(rho), float(beta)) == (p.kernel_rho, p.kernel_beta)
    back = model_of(ModelParams(), x)  # excitation_scale 1: the vector's matrix itself
    np.testing.assert_allclose(back.excitation_matrix, p.excitation_matrix)
    np.testing.assert_array_equal(to_vector(back), x)
    np.testing.assert_array_equal(to_vector(values), x)
    with pytest.raises(ValueError, match="to_vector: values lack kernel_beta"):
        to_vector({k: v for k, v in values.items() if k != "kernel_beta"})
    with pytest.raises(ValueError, match="from_vector: a vector of 7 values; allowed: 8"):
        from_vector(x[:7])
    assert [BOUNDS[name] for name in PARAMETERS] == BOX


def test_the_hessian_is_computed_once_per_optimiser_run(monkeypatch):
    calls = {"hessian": 0, "run": 0}
    hessian, run = torch.autograd.functional.hessian, fit_module.Maximiser.run

    def counted_hessian(*args, **kwargs):
        calls["hessian"] += 1
        return hessian(*args, **kwargs)

    def counted_run(self, *args, **kwargs):
        calls["run"] += 1
        return run(self, *args, **kwargs)

    monkeypatch.setattr(torch.autograd.functional, "hessian", counted_hessian)
    monkeypatch.setattr(fit_module.Maximiser, "run", counted_run)
    fit = calibrate(_model_log(40, seed=3), PARAMS, CalibrationConfig(profile=[]))
    assert fit.converged and calls["run"] in (1, 2) and calls["hessian"] == calls["run"], calls


# ------------------------------------------------------------------ refusals
def _model_log(streams: int, seed: int, effort: float | None = None) -> IncidentLog:
    """The continuous-time model's incidents at the baseline on a random record (with
    ``effort``: every piece under the Human at that effort)."""
    record = _random_log(seed, streams)
    if effort is not None:
        record = IncidentLog(tuple(dataclasses.replace(
            s, regimes=np.full(len(s.starts), HUMAN), efforts=np.full(len(s.starts), effort))
            for s in record.streams))
    return Process.of(PARAMS).simulate_log(record, np.random.default_rng(seed))


def test_a_microstep_that_is_not_the_simulators_is_refused():
    with pytest.raises(ValueError) as err:
        calibrate(_model_log(5, seed=1), PARAMS, CalibrationConfig(microstep=0.03))
    assert str(err.value) == ("calibration.microstep: 0.03 is not the simulator's microstep "
                              "(env.params.microstep=0.01); allowed: null (continuous time, "
                              "for a real log) or 0.01 (the exact likelihood of the "
                              "simulator's logs)")


def test_a_log_that_cannot_identify_a_parameter_says_which_and_keeps_its_start():
    # effort 1 throughout damps every excitation: A and the kernel shape do not act
    log = _model_log(60, seed=2, effort=1.0)
    fit = calibrate(log, PARAMS, CalibrationConfig(profile=["kernel_rho"]))
    flat = ["excitation_ss", "excitation_sa", "excitation_as", "excitation_aa", "kernel_rho",
            "kernel_beta"]
    assert fit.unidentified == flat and fit.converged
    start = dict(zip(PARAMETERS, start_point(log, PARAMS)))
    for name in flat:
        e = fit.estimates[name]
        assert e.value == start[name] and np.isnan(e.se) and np.isnan(e.profile_low), e
    for name in ("baseline_state", "baseline_action"):  # the baselines are the rates
        assert np.isfinite(fit.estimates[name].se)
        i = PARAMETERS.index(name)
        assert fit.estimates[name].value == pytest.approx(log.counts()[i] / log.observed_time(),
                                                          rel=1e-5)
    assert len(fit.unreliable) == 1 and fit.unreliable[0].startswith(
        "the log does not identify excitation_ss, excitation_sa, excitation_as, excitation_aa, "
        "kernel_rho, kernel_beta: the likelihood does not depend on them")
    assert fit.warnings == fit.unreliable and np.isnan(fit.branching["mixture"].se)
    assert "(not identified: the optimiser's start)" in table(fit)
    # one incident type only: the other type's excitation (A's column) does not act
    only_s = IncidentLog(tuple(dataclasses.replace(s, times=s.times[s.types == 0],
                                                   types=s.types[s.types == 0],
                                                   marks=s.marks[s.types == 0])
                               for s in _model_log(60, seed=3).streams))
    fit = calibrate(only_s, PARAMS, CalibrationConfig(profile=[]))
    assert fit.unidentified == ["excitation_sa", "excitation_aa"], fit.unidentified
    assert {"baseline_action", "excitation_as"} <= set(fit.at_bound)
    assert fit.unreliable


def test_a_model_log_is_identified_and_reliable():
    fit = calibrate(_model_log(60, seed=4), PARAMS, CalibrationConfig(profile=[]))
    assert fit.unidentified == [] and fit.unreliable == [] and fit.converged


def test_an_unreliable_fit_writes_its_parameter_file_only_on_request(tmp_path):
    fit = calibrate(_model_log(40, seed=5), PARAMS, CalibrationConfig(profile=[],
                                                                       max_iterations=1))
    assert not fit.converged and fit.unreliable[0].startswith("the optimiser did not converge")
    assert fit.params is not None  # a model, but not the maximum
    written = write_run(tmp_path / "a", fit, "log.csv")
    assert not (tmp_path / "a" / PARAMS_FILE).exists() and len(written) == 3
    write_run(tmp_path / "b", fit, "log.csv", write_unreliable=True)
    header = (tmp_path / "b" / PARAMS_FILE).read_text().split("defaults:")[0]
    assert "# UNRELIABLE, written on request (calibration.write_unreliable=true):" in header
    assert f"#   {fit.unreliable[0]}" in header


def test_a_log_too_small_to_locate_a_maximum_says_so(tmp_path):
    path = tmp_path / "log.csv"
    path.write_text("\n".join(GOOD) + "\n")  # one stream, two incidents
    fit = calibrate(read_log(path), PARAMS, CalibrationConfig(profile=[], max_iterations=50))
    assert not fit.converged and fit.unreliable[0].startswith("the optimiser did not converge")
    assert ("the observed information is not positive definite where it stopped: the log "
            "holds too little to locate a maximum") in fit.unreliable[0]


def test_the_command_refuses_a_bad_microstep_and_an_unconverged_fit(tmp_path):
    write_log(tmp_path / "log.csv", _model_log(40, seed=6))
    done = _run(["oversight_rl.calibrate", "data=log.csv", "calibration.microstep=0.03"],
                tmp_path)
    assert done.returncode == 2 and done.stderr.strip().splitlines() == [
        ("error: calibration.microstep: 0.03 is not the simulator's microstep "
         "(env.params.microstep=0.01); allowed: null (continuous time, for a real log) or 0.01 "
         "(the exact likelihood of the simulator's logs)")], done.stderr
    assert not (tmp_path / "outputs").exists()
    run = tmp_path / "cal"
    done = _run(["oversight_rl.calibrate", "data=log.csv", "calibration.profile=[]",
                 "calibration.max_iterations=1", f"hydra.run.dir={run}"], tmp_path)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 1 and len(lines) == 1, done.stderr
    assert lines[0].startswith("error: no parameter file: the optimiser did not converge "
                               "(STOP: TOTAL NO. OF ITERATIONS REACHED LIMIT"), lines
    assert lines[0].endswith("calibration.write_unreliable=true writes the file with these "
                             "reasons in its header)"), lines
    assert not (run / PARAMS_FILE).exists() and (run / "table.md").is_file()
    assert "python -m oversight_rl.train" not in done.stdout
    assert json.loads((run / "summary.json").read_text())["status"]["valid"] is False


# ------------------------------------------------------------------ a newcomer's first run
def test_the_example_log_is_the_simulators_baseline_log(tmp_path):
    log, invalid = simulate_log(PARAMS, Schedule(), EXAMPLE_STREAMS, EXAMPLE_SEED)
    assert invalid == 0
    assert write_log(tmp_path / "again.csv", log).read_text() == EXAMPLE.read_text()


def test_the_docs_first_calibration_runs_as_written(tmp_path):
    docs = (Path(__file__).parents[1] / "docs" / "calibration.md").read_text()
    first = docs.split("```bash\n")[1].split("```")[0]
    commands = [line.split("#")[0].split() for line in first.splitlines()
                if line.startswith("python -m oversight_rl.calibrate")]
    assert [c[3] for c in commands] == ["example=incidents.csv", "data=incidents.csv"]
    for command in commands:
        done = _run(command[2:], tmp_path)
        assert done.returncode == 0, done.stderr[-2000:]
    (run,) = (tmp_path / "outputs" / "calibrate").iterdir()
    assert (run / PARAMS_FILE).is_file()
    summary = json.loads((run / "summary.json").read_text())
    assert summary["status"]["valid"] and summary["warnings"] == []
    assert f"--config-dir {run / 'conf'} env=calibrated" in done.stdout


def test_a_log_in_seconds_with_its_time_unit_gives_the_same_estimates():
    log = _model_log(60, seed=7)
    seconds = IncidentLog(tuple(dataclasses.replace(
        s, horizon=s.horizon * 3600, times=s.times * 3600, starts=s.starts * 3600)
        for s in log.streams))
    hours = calibrate(log, PARAMS, CalibrationConfig(profile=[]))
    rescaled = calibrate(seconds, PARAMS, CalibrationConfig(profile=[], time_unit=1 / 3600))
    np.testing.assert_allclose(rescaled.vector(), hours.vector(), rtol=1e-5)
    assert rescaled.observed_time == pytest.approx(hours.observed_time)
    # read as model units, the same incidents are another process: lags of thousands of units
    unscaled = calibrate(seconds, PARAMS, CalibrationConfig(profile=[]))
    assert np.abs(unscaled.vector() / hours.vector() - 1).max() > 0.5


# ------------------------------------------------------------------ warnings and numbers
def test_warnings_are_for_the_mixture_and_the_power_law_tail_is_a_note():
    def messages(mixture, power):
        return _branching_messages({"mixture": Interval(*mixture), "power_law": Interval(*power)},
                                   0.9)

    warnings, notes = messages((0.4, 0.05, 0.33, 0.49), (0.8, 0.2, 0.57, 1.13))
    assert warnings == [] and notes[0].startswith("the 90% interval of the power law's branching "
                                                  "ratio reaches 1 ([0.57, 1.13])")
    warnings, notes = messages((0.4, 0.05, 0.33, 0.49), (1.2, 0.2, 0.86, 1.67))
    assert warnings == [] and "allow_explosive: true" in notes[0]
    warnings, notes = messages((0.8, 0.15, 0.62, 1.03), (0.9, 0.2, 0.66, 1.25))
    assert warnings[0].startswith("the 90% interval of the branching ratio reaches 1")
    warnings, notes = messages((1.1, 0.1, 0.95, 1.3), (1.2, 0.2, 0.86, 1.67))
    assert "the fitted process is explosive" in warnings[0] and notes == []
    nan = math.nan  # no standard error: the interval says nothing
    assert messages((0.4, nan, nan, nan), (0.5, nan, nan, nan)) == ([], [])


def test_the_branching_intervals_are_on_the_log_scale():
    fit = calibrate(_model_log(40, seed=8), PARAMS, CalibrationConfig(profile=[]))
    for b in fit.branching.values():
        assert b.low > 0 and b.low * b.high == pytest.approx(b.value ** 2)
        assert math.log(b.high / b.value) == pytest.approx(1.6448536 * b.se / b.value)


def test_summary_json_keeps_infinite_and_missing_apart(tmp_path):
    fit = calibrate(_model_log(40, seed=9), PARAMS, CalibrationConfig(profile=[]))
    fit.estimates["kernel_beta"] = dataclasses.replace(fit.estimates["kernel_beta"],
                                                       profile_high=math.inf, se=math.nan)
    fit.branching["power_law"] = Interval(math.inf, math.nan, math.nan, math.nan)
    write_json(tmp_path / "summary.json", summary(fit))
    back = json.loads((tmp_path / "summary.json").read_text())
    beta = back["estimates"]["kernel_beta"]
    assert (beta["profile_high"], beta["se"]) == ("inf", "nan")
    assert back["branching_ratio"]["power_law"]["value"] == "inf"
    assert json_numbers([-math.inf, 1.5, None]) == ["-inf", 1.5, None]
    for name, e in fit.estimates.items():  # float reads every number back
        for key, value in e.as_dict().items():
            got = float(back["estimates"][name][key])
            assert got == value or (math.isnan(got) and math.isnan(value)), (name, key)
    # the evaluation summaries' reader still refuses a non-finite statistic
    (tmp_path / "summary.json").write_text('{"status": {"valid": true}, "a": {"mean": NaN}}')
    with pytest.raises(ValueError, match="a.mean is not a finite number"):
        read_summary(tmp_path)


def test_the_fit_says_what_it_is_doing(caplog, monkeypatch):
    monkeypatch.setattr(fit_module, "PROGRESS_SECONDS", 0.0)
    with caplog.at_level(logging.INFO, logger="oversight_rl.calibration.fit"):
        calibrate(_model_log(20, seed=10), PARAMS, CalibrationConfig(profile=["kernel_beta"],
                                                                     bootstrap=2))
    said = [r.getMessage() for r in caplog.records]
    for start in ("the log's histories (one pass over its 20 streams)",
                  "maximising the likelihood over 8 parameters", "1 optimiser iterations so far",
                  "stopped after", "profile-likelihood interval of kernel_beta",
                  "time-rescaling check", "bootstrap log 1 of 2", "bootstrap log 2 of 2"):
        assert any(m.strip().startswith(start) for m in said), (start, said)
    assert said[0].startswith("the log's histories")
