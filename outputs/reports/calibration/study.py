"""The validation of the calibration (docs/calibration.md) on logs simulated by the project's own
simulator at known parameters, under one fixed supervision schedule (calibration.simulate.Schedule:
effort 0.3 on [0, 4) and 0.7 on [4, 8) under the Human, switching intensity 0.5, half the
streams starting under the AI).

    python outputs/reports/calibration/study.py replicate --jobs 2      # results/replications.csv
    python outputs/reports/calibration/study.py profiles --jobs 2       # results/profiles.csv
    python outputs/reports/calibration/study.py intervals --jobs 2      # results/intervals_*.csv
    python outputs/reports/calibration/study.py misspecified --jobs 2   # results/misspecified.csv
    python outputs/reports/calibration/study.py bootstrap --jobs 2      # results/bootstrap.csv
    python outputs/reports/calibration/study.py timing                  # results/timing.json
    python outputs/reports/calibration/study.py summarise               # tables/ and figures/

Each stage appends to its CSV and skips the tasks already there, so a stopped stage continues
when run again. Every fit is ``oversight_rl.calibration.calibrate`` (what the command runs);
``timing`` runs the command itself on a 1,000-stream log.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import os
import subprocess
import sys
import time
from functools import partial
from multiprocessing import Pool
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
RESULTS, TABLES, FIGURES = HERE / "results", HERE / "tables", HERE / "figures"
CONFIGS = {"baseline": 1.0, "excitation_1.5": 1.5}  # excitation_scale of each configuration
SIZES = (50, 200, 1000)
LIKELIHOODS = {"continuous": None, "microstep": 0.01}  # calibration.microstep
MISSPECIFIED = ("baseline_shift", "no_damping")
PROFILED = ("kernel_rho", "kernel_beta")


def _seed(kind: int, config: int, size: int, rep: int) -> int:
    return 10**8 * kind + 10**7 * config + 10**4 * size + rep


def _true_values(scale: float) -> dict[str, float]:
    from oversight_rl.calibration.likelihood import branching_ratios, from_vector, to_vector
    from oversight_rl.physics import ModelParams

    p = ModelParams(excitation_scale=scale)
    return {**from_vector(to_vector(p)),
            **{f"branching_{k}": v for k, v in branching_ratios(p).items()}}


def _row(fit, **about) -> dict:
    from oversight_rl.calibration.likelihood import PARAMETERS

    row = dict(about)
    for name in PARAMETERS:
        e = fit.estimates[name]
        row.update({f"{name}": e.value, f"{name}_se": e.se, f"{name}_low": e.low,
                    f"{name}_high": e.high, f"{name}_profile_low": e.profile_low,
                    f"{name}_profile_high": e.profile_high})
    for key, b in fit.branching.items():
        row.update({f"branching_{key}": b.value, f"branching_{key}_se": b.se,
                    f"branching_{key}_low": b.low, f"branching_{key}_high": b.high})
    for name, g in fit.goodness.items():
        row.update({f"ks_{name}": g["ks"], f"ks_{name}_p": g["p_value"]})
    row.update({"converged": fit.converged, "at_bound": ";".join(fit.at_bound),
                "incidents": sum(fit.incidents), "fit_seconds": fit.fit_seconds})
    return row


def _simulate(scale: float, streams: int, seed: int, kind: str = "model"):
    """A log of the configuration, well specified or with one misspecification."""
    import torch

    from oversight_rl.calibration.simulate import Schedule, simulate_log
    from oversight_rl.physics import ModelParams

    torch.set_num_threads(1)
    params = ModelParams(excitation_scale=scale)
    schedule = Schedule()
    if kind == "model":
        return simulate_log(params, schedule, streams, seed)
    if kind == "baseline_shift":  # the baseline intensities x 1.5 from t = 4 on
        return simulate_log(params, schedule, streams, seed, change_at=4.0,
                            changed=dataclasses.replace(params, baseline_state=0.525,
                                                        baseline_action=0.375))
    if kind == "no_damping":  # effort logged as scheduled, but it does not damp the excitation
        log, invalid = simulate_log(params, dataclasses.replace(
            schedule, effort_changes=((0.0, 0.0),)), streams, seed)
        return _claim_effort(log, schedule), invalid
    raise ValueError(kind)


def _claim_effort(log, schedule):
    """The log with the schedule's effort recorded under the Human (pieces split at its
    changes), whatever the effort the simulation applied."""
    from oversight_rl.calibration.log import IncidentLog
    from oversight_rl.physics import HUMAN

    changes = np.array([t for t, _ in schedule.effort_changes])
    out = []
    for s in log.streams:
        starts = np.unique(np.concatenate([s.starts, changes[changes < s.horizon]]))
        regime = s.regimes[np.searchsorted(s.starts, starts, side="right") - 1]
        effort = np.array([schedule.effort_at(t) for t in starts])
        out.append(dataclasses.replace(s, starts=starts, regimes=regime,
                                       efforts=np.where(regime == HUMAN, effort, np.nan)))
    return IncidentLog(tuple(out))


def _replicate(task: tuple, likelihoods: tuple[str, ...] = tuple(LIKELIHOODS),
               profiled: tuple[str, ...] = PROFILED) -> list[dict]:
    from oversight_rl.calibration.fit import CalibrationConfig, calibrate
    from oversight_rl.physics import ModelParams

    config, size, rep = task
    ci, scale = list(CONFIGS).index(config), CONFIGS[config]
    seed = _seed(0, ci, size, rep)
    log, invalid = _simulate(scale, size, seed)
    rows = []
    for name in likelihoods:  # profiles for the exact likelihood only
        microstep = LIKELIHOODS[name]
        settings = CalibrationConfig(profile=list(profiled) if microstep else [],
                                     microstep=microstep)
        fit = calibrate(log, ModelParams(excitation_scale=scale), settings)
        rows.append(_row(fit, config=config, streams=size, rep=rep, seed=seed, likelihood=name,
                         invalid=invalid))
    return rows


def _intervals(task: tuple, logs: int = 39, likelihood: str = "continuous") -> list[dict]:
    """One log fitted with ``logs`` bootstrap logs (bootstrap-t intervals). ``continuous``: a
    log of the continuous-time model at the truth, on the supervision record of the
    simulator's log of the same seed, and the continuous likelihood; ``microstep``: the log of
    ``replicate`` (same seed: the same fit and Wald intervals) with the exact likelihood and
    the discretised bootstrap."""
    from oversight_rl.calibration.bootstrap import Process
    from oversight_rl.calibration.fit import CalibrationConfig, calibrate
    from oversight_rl.physics import ModelParams

    config, size, rep = task
    ci, scale = list(CONFIGS).index(config), CONFIGS[config]
    p = ModelParams(excitation_scale=scale)
    if likelihood == "microstep":
        seed = _seed(0, ci, size, rep)
        log, invalid = _simulate(scale, size, seed)
    else:
        seed = _seed(10, ci, size, rep)
        record, invalid = _simulate(scale, size, seed)
        log = Process.of(p).simulate_log(record, np.random.default_rng(seed))
    fit = calibrate(log, p, CalibrationConfig(profile=[], bootstrap=logs, bootstrap_seed=seed,
                                              microstep=LIKELIHOODS[likelihood]))
    row = _row(fit, config=config, streams=size, rep=rep, seed=seed, likelihood=likelihood,
               invalid=invalid, bootstrap_logs=logs)
    for table in (fit.estimates, fit.branching):
        for name, e in table.items():
            key = name if table is fit.estimates else f"branching_{name}"
            row.update({f"{key}_bootstrap_low": e.bootstrap_low,
                        f"{key}_bootstrap_high": e.bootstrap_high})
    return [row]


def _model_logs(task: tuple) -> list[dict]:
    """The record of ``replicate``'s log (same seed) with its incidents simulated again by the
    model's own discretisation (``Process.simulate_microsteps`` at the truth), fitted with the
    exact likelihood: is the simulator's spread of the estimates the model's?"""
    from oversight_rl.calibration.bootstrap import Process
    from oversight_rl.calibration.fit import CalibrationConfig, calibrate
    from oversight_rl.physics import ModelParams

    config, size, rep = task
    ci, scale = list(CONFIGS).index(config), CONFIGS[config]
    p = ModelParams(excitation_scale=scale)
    seed = _seed(0, ci, size, rep)
    record, invalid = _simulate(scale, size, seed)
    microstep = LIKELIHOODS["microstep"]
    log = Process.of(p).simulate_log(record, np.random.default_rng(seed + 7), microstep)
    fit = calibrate(log, p, CalibrationConfig(profile=[], microstep=microstep))
    return [_row(fit, config=config, streams=size, rep=rep, seed=seed, likelihood="microstep",
                 invalid=invalid)]


def _misspecified(task: tuple, likelihoods: tuple[str, ...] = tuple(LIKELIHOODS)) -> list[dict]:
    from oversight_rl.calibration.fit import CalibrationConfig, calibrate
    from oversight_rl.physics import ModelParams

    kind, size, rep = task
    seed = _seed(1 + MISSPECIFIED.index(kind), 0, size, rep)
    log, invalid = _simulate(1.0, size, seed, kind)
    rows = []
    for name in likelihoods:
        microstep = LIKELIHOODS[name]
        fit = calibrate(log, ModelParams(), CalibrationConfig(profile=[], microstep=microstep))
        rows.append(_row(fit, misspecification=kind, streams=size, rep=rep, seed=seed,
                         likelihood=name, invalid=invalid))
    return rows


def _bootstrapped(task: tuple, logs: int = 19) -> list[dict]:
    """One log (the model's, or a misspecified one) fitted with the KS check's bootstrap."""
    from oversight_rl.calibration.fit import CalibrationConfig, calibrate
    from oversight_rl.physics import ModelParams

    kind, size, rep = task
    seed = _seed(5 + ("model", *MISSPECIFIED).index(kind), 0, size, rep)
    log, _ = _simulate(1.0, size, seed, kind)
    fit = calibrate(log, ModelParams(), CalibrationConfig(profile=[], bootstrap=logs,
                                                          bootstrap_seed=seed))
    row = {"logs": kind, "streams": size, "rep": rep, "seed": seed, "likelihood": "continuous",
           "bootstrap_logs": logs, "fit_seconds": fit.fit_seconds}
    for name, g in fit.goodness.items():
        row.update({f"ks_{name}": g["ks"], f"ks_{name}_p": g["p_value"],
                    f"ks_{name}_bootstrap_p": g["bootstrap_p_value"]})
    return [row]


def _run_tasks(worker, tasks: list[tuple], path: Path, key: tuple[str, ...], jobs: int,
               likelihoods: list[str]) -> None:
    """Run the tasks (``key`` values) whose rows lack one of ``likelihoods``, appending rows."""
    done = set()
    if path.is_file():
        with path.open() as f:
            done = {(*(str(r[k]) for k in key), r["likelihood"]) for r in csv.DictReader(f)}
    todo = [t for t in tasks
            if any((*(str(x) for x in t), lk) not in done for lk in likelihoods)]
    print(f"{path.name}: {len(tasks) - len(todo)} of {len(tasks)} tasks done, {len(todo)} to run",
          flush=True)
    path.parent.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    with Pool(jobs) as pool:
        for i, rows in enumerate(pool.imap_unordered(worker, todo), start=1):
            new = not path.is_file()
            with path.open("a", newline="") as f:
                writer = csv.DictWriter(f, fieldnames=list(rows[0]))
                if new:
                    writer.writeheader()
                writer.writerows(rows)
            if i % 10 == 0 or i == len(todo):
                print(f"  {i}/{len(todo)} ({time.perf_counter() - start:.0f} s)", flush=True)


def replicate(args) -> None:
    tasks = [(c, n, r) for c in args.configs for n in args.sizes for r in range(args.reps)]
    _run_tasks(partial(_replicate, likelihoods=tuple(args.likelihoods),
                       profiled=PROFILED if args.profiles else ()),
               tasks,
               RESULTS / "replications.csv", ("config", "streams", "rep"), args.jobs,
               args.likelihoods)


def profiles(args) -> None:
    """The logs of ``replicate`` (same seeds), fitted with the exact likelihood and a profile
    interval for every parameter: results/profiles.csv."""
    from oversight_rl.calibration.likelihood import PARAMETERS

    tasks = [(c, n, r) for c in args.configs for n in args.sizes for r in range(args.reps)]
    _run_tasks(partial(_replicate, likelihoods=("microstep",), profiled=tuple(PARAMETERS)),
               tasks, RESULTS / "profiles.csv", ("config", "streams", "rep"), args.jobs,
               ["microstep"])


def intervals(args) -> None:
    """Bootstrap-t against Wald intervals: results/intervals_<likelihood>.csv."""
    tasks = [(c, n, r) for c in args.configs for n in args.sizes for r in range(args.reps)]
    for likelihood in args.likelihoods:
        _run_tasks(partial(_intervals, logs=args.logs, likelihood=likelihood), tasks,
                   RESULTS / f"intervals_{likelihood}.csv", ("config", "streams", "rep"),
                   args.jobs, [likelihood])


def model_logs(args) -> None:
    """``replicate``'s records with the model's own discretised incidents:
    results/model_logs.csv."""
    tasks = [(c, n, r) for c in args.configs for n in args.sizes for r in range(args.reps)]
    _run_tasks(_model_logs, tasks, RESULTS / "model_logs.csv", ("config", "streams", "rep"),
               args.jobs, ["microstep"])


def multistart(args) -> None:
    """Is the estimate the likelihood's global maximum? The ``--reps`` fits of ``replicate``
    (exact likelihood, ``--configs`` / ``--sizes``) whose ``rho`` is furthest from the truth in
    standard errors, refitted from the truth and from three other kernel shapes:
    results/multistart.csv (the best refit's log-likelihood gain over the estimate)."""
    import torch

    from oversight_rl.calibration.fit import BOX, Maximiser
    from oversight_rl.calibration.likelihood import LogLikelihood, from_vector, to_vector
    from oversight_rl.common.files import write_csv
    from oversight_rl.physics import ModelParams

    torch.set_num_threads(1)
    out = []
    for config in args.configs:
        scale = CONFIGS[config]
        base, truth = ModelParams(excitation_scale=scale), _true_values(scale)
        for size in args.sizes:
            fits = [r for r in _read(RESULTS / "replications.csv") if r["config"] == config
                    and r["streams"] == size and r["likelihood"] == "microstep"]
            fits.sort(key=lambda r: -abs(r["kernel_rho"] - truth["kernel_rho"])
                      / r["kernel_rho_se"])
            for r in fits[:args.reps]:
                log, _ = _simulate(scale, size, int(r["seed"]))
                ll = LogLikelihood.of(log, base, LIKELIHOODS["microstep"])
                top = float(ll(torch.tensor(to_vector(r), dtype=torch.float64)))
                starts = (to_vector({**truth, "kernel_rho": rho, "kernel_beta": beta})
                          for rho, beta in ((2.0, 1.5), (0.5, 4.0), (8.0, 0.8), (1.0, 2.0)))
                best, x = max((Maximiser(ll, 2000)(start, BOX) for start in starts),
                              key=lambda fit: fit[0])
                out.append({"config": config, "streams": size, "rep": int(r["rep"]),
                            "rho_error_in_se": (r["kernel_rho"] - truth["kernel_rho"])
                            / r["kernel_rho_se"], "kernel_rho": r["kernel_rho"],
                            "kernel_beta": r["kernel_beta"], "log_likelihood": top,
                            "best_refit_gain": best - top,
                            "refit_rho": from_vector(x)["kernel_rho"],
                            "refit_beta": from_vector(x)["kernel_beta"]})
                print(out[-1], flush=True)
    write_csv(RESULTS / "multistart.csv", out)


def misspecified(args) -> None:
    tasks = [(k, n, r) for k in MISSPECIFIED for n in args.sizes for r in range(args.reps)]
    _run_tasks(partial(_misspecified, likelihoods=tuple(args.likelihoods)), tasks,
               RESULTS / "misspecified.csv", ("misspecification", "streams", "rep"), args.jobs,
               args.likelihoods)


def bootstrap(args) -> None:
    tasks = [(k, n, r) for k in args.kinds for n in args.sizes for r in range(args.reps)]
    _run_tasks(_bootstrapped, tasks, RESULTS / "bootstrap.csv", ("logs", "streams", "rep"),
               args.jobs, ["continuous"])


def timing(args) -> None:
    """The command itself on 1,000-stream logs: a baseline log (both likelihoods: the fit time
    of issue 24) and one whose baseline changes halfway (its QQ figure); the run folders go to
    ``runs/``."""
    from oversight_rl.calibration.log import write_log

    out = {}
    cases = (("baseline_continuous", "model", []),
             ("baseline_microstep", "model", ["calibration.microstep=0.01"]),
             ("baseline_shift_microstep", "baseline_shift", ["calibration.microstep=0.01"]))
    for i, (name, kind, extra) in enumerate(cases):
        log, _ = _simulate(1.0, 1000, _seed(9, i, 1000, 0), kind)
        data = Path(os.path.relpath(RESULTS / f"{kind}_1000.csv"))
        write_log(data, log)
        run = Path(os.path.relpath(HERE / "runs" / name))
        command = [sys.executable, "-m", "oversight_rl.calibrate", f"data={data}",
                   f"hydra.run.dir={run}", *extra]
        start = time.perf_counter()
        subprocess.run(command, check=True, env={**os.environ, "OMP_NUM_THREADS": "1"},
                       capture_output=True)
        wall = time.perf_counter() - start
        summary = json.loads((run / "summary.json").read_text())
        out[name] = {"command": " ".join(["python", *command[1:]]), "wall_seconds": wall,
                     "fit_seconds": summary["fit_seconds"],
                     "incidents": summary["log"]["incidents"],
                     "converged": summary["status"]["converged"],
                     "ks_p": {k: v["p_value"] for k, v in summary["goodness_of_fit"].items()}}
        print(name, out[name], flush=True)
        data.unlink()  # about 1 MB; the stage makes it again
    (RESULTS / "timing.json").write_text(json.dumps(out, indent=2) + "\n")


# ------------------------------------------------------------------------------ summaries
def _read(path: Path) -> list[dict]:
    with path.open() as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        for k, v in r.items():
            try:
                r[k] = float(v)
            except ValueError:
                pass
    return rows


def _mc(p: float, n: int) -> float:
    return math.sqrt(max(p * (1 - p), 1e-12) / n)


def summarise(args) -> None:
    from oversight_rl.calibration.likelihood import PARAMETERS, SYMBOLS
    from oversight_rl.common.files import write_csv

    TABLES.mkdir(exist_ok=True)
    FIGURES.mkdir(exist_ok=True)
    rows = _read(RESULTS / "replications.csv")
    names = [*PARAMETERS, "branching_mixture", "branching_power_law"]
    symbols = dict(zip(PARAMETERS, SYMBOLS)) | {"branching_mixture": "ratio (mixture)",
                                                "branching_power_law": "ratio (power law)"}
    stats, lines = [], []
    for config, scale in CONFIGS.items():
        truth = _true_values(scale)
        for likelihood in LIKELIHOODS:
            for size in sorted({int(r["streams"]) for r in rows}):
                mine = [r for r in rows if r["config"] == config and r["likelihood"] == likelihood
                        and r["streams"] == size]
                if not mine:
                    continue
                for name in names:
                    est = np.array([r[name] for r in mine])
                    finite = np.isfinite(est)
                    se = np.array([r[f"{name}_se"] for r in mine])
                    low = np.array([r[f"{name}_low"] for r in mine])
                    high = np.array([r[f"{name}_high"] for r in mine])
                    t = truth[name]
                    cover = float(np.mean((low <= t) & (t <= high)))
                    s = {"config": config, "likelihood": likelihood, "streams": size,
                         "parameter": symbols[name], "truth": t, "reps": len(mine),
                         "finite": int(finite.sum()),
                         "bias": float(np.mean(est[finite]) - t),
                         "bias_mc": float(np.std(est[finite]) / math.sqrt(finite.sum())),
                         "median_error": float(np.median(est[finite]) - t),
                         "rmse": float(np.sqrt(np.mean((est[finite] - t) ** 2))),
                         "sd": float(np.std(est[finite])), "mean_se": float(np.nanmean(se)),
                         "wald_coverage": cover, "wald_coverage_mc": _mc(cover, len(mine))}
                    plo = np.array([r.get(f"{name}_profile_low", np.nan) for r in mine])
                    phi = np.array([r.get(f"{name}_profile_high", np.nan) for r in mine])
                    if np.isfinite(plo).any():  # the fits that had profiles
                        pc = float(np.mean((plo <= t) & (t <= phi)))
                        s.update({"profile_coverage": pc,
                                  "profile_coverage_mc": _mc(pc, len(mine))})
                    stats.append(s)
                ks = {k: np.array([r[f"ks_{k}_p"] for r in mine]) for k in ("state", "action")}
                conv = np.mean([r["converged"] in (1.0, "True") for r in mine])
                lines.append((config, likelihood, size, len(mine), conv,
                              *(float(np.mean(ks[k] < 0.05)) for k in ks),
                              *(float(np.mean(ks[k] < 0.10)) for k in ks),
                              float(np.mean([r["fit_seconds"] for r in mine]))))
    write_csv(TABLES / "estimates.csv", stats)
    _estimates_markdown(stats)
    _ks_markdown(lines)
    _figures(stats)
    if (RESULTS / "misspecified.csv").is_file():
        _misspecified_tables(_read(RESULTS / "misspecified.csv"), rows)
    if (RESULTS / "bootstrap.csv").is_file():
        _bootstrap_table(_read(RESULTS / "bootstrap.csv"))
    if (RESULTS / "profiles.csv").is_file():
        _interval_table(_read(RESULTS / "profiles.csv"), "profile", TABLES / "profiles.md")
    bootstrapped = [r for lk in LIKELIHOODS if (RESULTS / f"intervals_{lk}.csv").is_file()
                    for r in _read(RESULTS / f"intervals_{lk}.csv")]
    if bootstrapped:
        _interval_table(bootstrapped, "bootstrap", TABLES / "intervals.md")
    _logs_table(rows, bootstrapped)


def _logs_table(replications: list[dict], bootstrapped: list[dict]) -> None:
    """Excitation x1.5: the Wald coverage and the estimates' sd / mean SE on the simulator's
    logs, the model's own discretised logs on the same records, and continuous-time logs."""
    from oversight_rl.calibration.likelihood import PARAMETERS, SYMBOLS

    def of(rows, likelihood, size):
        return [r for r in rows if r["config"] == "excitation_1.5"
                and r["likelihood"] == likelihood and r["streams"] == size]

    model = _read(RESULTS / "model_logs.csv") if (RESULTS / "model_logs.csv").is_file() else []
    kinds = [("simulator's logs, exact likelihood, 1,000", of(replications, "microstep", 1000)),
             ("model's discretised logs, same records, exact, 1,000", of(model, "microstep", 1000)),
             ("continuous-time logs, continuous likelihood, 1,000",
              of(bootstrapped, "continuous", 1000)),
             ("simulator's logs, exact likelihood, 4,000", of(replications, "microstep", 4000))]
    kinds = [(label, rows) for label, rows in kinds if rows]
    truth = _true_values(CONFIGS["excitation_1.5"])
    out = ["| parameter | truth | " + " | ".join(f"{label} ({len(rows)} fits)"
                                                for label, rows in kinds) + " |",
           "|---|---|" + "---|" * len(kinds)]
    for name, symbol in zip(PARAMETERS, SYMBOLS):
        t, cells = truth[name], []
        for _, rows in kinds:
            est = np.array([r[name] for r in rows])
            low = np.array([r[f"{name}_low"] for r in rows])
            high = np.array([r[f"{name}_high"] for r in rows])
            se = np.array([r[f"{name}_se"] for r in rows])
            cover = float(np.mean((low <= t) & (t <= high)))
            cells.append(f"{cover:.2f} (sd {np.std(est):.4f}, SE {np.nanmean(se):.4f})")
        out.append(f"| {symbol} | {t:.4g} | " + " | ".join(cells) + " |")
    (TABLES / "excitation_logs.md").write_text("\n".join(out) + "\n")


def _interval_table(rows: list[dict], other: str, path: Path) -> None:
    """Wald against the ``other`` (profile or bootstrap) intervals of the same fits: coverage,
    the intervals that lie below or above the truth, mean width."""
    from oversight_rl.calibration.likelihood import PARAMETERS, SYMBOLS

    out = [(f"| configuration | likelihood | streams | fits | parameter | truth | Wald coverage "
            f"(MC se) | interval below / above the truth | {other} coverage (MC se) | below / "
            f"above | mean width, Wald / {other} |"),
           "|---|---|---|---|---|---|---|---|---|---|---|"]
    cells_of = sorted({(r["config"], r["likelihood"], int(r["streams"])) for r in rows},
                      key=lambda c: (list(CONFIGS).index(c[0]), c[1], c[2]))
    for config, likelihood, size in cells_of:
        truth = _true_values(CONFIGS[config])
        mine = [r for r in rows if (r["config"], r["likelihood"], r["streams"])
                == (config, likelihood, size)]
        for name, symbol in zip(PARAMETERS, SYMBOLS):
            t, cells, widths = truth[name], [], []
            for prefix in ("", f"_{other}"):
                low = np.array([r[f"{name}{prefix}_low"] for r in mine])
                high = np.array([r[f"{name}{prefix}_high"] for r in mine])
                if np.isnan(low).all():  # fitted without them (--logs 0)
                    cells += ["", ""]
                    widths.append(math.nan)
                    continue
                below, above = float(np.mean(high < t)), float(np.mean(low > t))
                cover = float(np.mean((low <= t) & (t <= high)))
                cells += [f"{cover:.2f} ({_mc(cover, len(mine)):.2f})",
                          f"{below:.2f} / {above:.2f}"]
                widths.append(float(np.nanmean(high - low)))
            out.append(f"| {config} | {likelihood} | {size} | {len(mine)} | {symbol} | {t:.4g} | "
                       f"{' | '.join(cells)} | {widths[0]:.4f} / {widths[1]:.4f} |")
    path.write_text("\n".join(out) + "\n")


def _bootstrap_table(rows: list[dict]) -> None:
    """Rejections at 5% by the command's bootstrap p-values beside the plain KS p-values."""
    out = [("| logs | streams | fits | bootstrap logs each | bootstrap p <= 0.05 (S / A / either) "
            "| KS p < 0.05 (S / A / either) | mean bootstrap p (S / A) |"),
           "|---|---|---|---|---|---|---|"]
    for kind in dict.fromkeys(r["logs"] for r in rows):
        for size in SIZES:
            mine = [r for r in rows if r["logs"] == kind and r["streams"] == size]
            if not mine:
                continue
            boot = {k: np.array([r[f"ks_{k}_bootstrap_p"] for r in mine]) <= 0.05 + 1e-12
                    for k in ("state", "action")}
            plain = {k: np.array([r[f"ks_{k}_p"] for r in mine]) < 0.05 for k in boot}
            cells = [f"{b['state'].mean():.2f} / {b['action'].mean():.2f} / "
                     f"{(b['state'] | b['action']).mean():.2f}" for b in (boot, plain)]
            means = " / ".join(f"{np.mean([r[f'ks_{k}_bootstrap_p'] for r in mine]):.3f}"
                               for k in boot)
            out.append(f"| {kind} | {size} | {len(mine)} | {int(mine[0]['bootstrap_logs'])} | "
                       f"{cells[0]} | {cells[1]} | {means} |")
    (TABLES / "bootstrap.md").write_text("\n".join(out) + "\n")


def _estimates_markdown(stats: list[dict]) -> None:
    out = []
    for config in CONFIGS:
        for likelihood in LIKELIHOODS:
            mine = [s for s in stats if s["config"] == config and s["likelihood"] == likelihood]
            if not mine:
                continue
            out += [f"### {config}, {likelihood} likelihood", "",
                    ("| parameter | truth | streams | reps | bias (MC se) | median error | RMSE | "
                    "sd | mean SE | Wald 90% coverage (MC se) | profile 90% coverage (MC se) |"),
                    "|---|---|---|---|---|---|---|---|---|---|---|"]
            for s in mine:
                prof = (f"{s['profile_coverage']:.2f} ({s['profile_coverage_mc']:.2f})"
                        if "profile_coverage" in s else "")
                finite = "" if s["finite"] == s["reps"] else f" ({s['finite']} finite)"
                out.append(f"| {s['parameter']} | {s['truth']:.4g} | {s['streams']} | "
                           f"{s['reps']}{finite} | {s['bias']:+.4f} ({s['bias_mc']:.4f}) | "
                           f"{s['median_error']:+.4f} | {s['rmse']:.4f} | {s['sd']:.4f} | "
                           f"{s['mean_se']:.4f} | {s['wald_coverage']:.2f} "
                           f"({s['wald_coverage_mc']:.2f}) | {prof} |")
            out.append("")
    (TABLES / "estimates.md").write_text("\n".join(out))


def _ks_markdown(lines: list[tuple]) -> None:
    out = [("| configuration | likelihood | streams | reps | converged | KS reject 5% (S / A) | "
           "KS reject 10% (S / A) | mean fit time (s, with the profiles) |"),
           "|---|---|---|---|---|---|---|---|"]
    for c, lk, n, reps, conv, s5, a5, s10, a10, secs in lines:
        out.append(f"| {c} | {lk} | {n:g} | {reps} | {conv:.2f} | {s5:.2f} / {a5:.2f} | "
                   f"{s10:.2f} / {a10:.2f} | {secs:.2f} |")
    (TABLES / "goodness_of_fit.md").write_text("\n".join(out) + "\n")


def _misspecified_tables(rows: list[dict], null: list[dict]) -> None:
    """Rejection rates of the KS check on misspecified logs: at its own p-values (conservative
    with estimated parameters) and size-corrected, against critical values taken from the
    model's own logs of the same size (the 97.5% quantile of each type's KS statistic, so that
    "either type" rejects about 5% of the model's logs: a parametric bootstrap at the truth)."""
    out = [("| logs | likelihood | streams | reps | KS p < 0.05 (S / A / either) | "
            "size-corrected 5% (S / A / either) | mean KS statistic (S / A) |"),
           "|---|---|---|---|---|---|---|"]
    model = [r for r in null if r["config"] == "baseline"]
    groups = [("model (baseline)", model)]
    groups += [(k, [r for r in rows if r["misspecification"] == k]) for k in MISSPECIFIED]
    plot = {}
    for label, mine_all in groups:
        for likelihood in LIKELIHOODS:
            for size in SIZES:
                mine = [r for r in mine_all if r["likelihood"] == likelihood
                        and r["streams"] == size]
                reference = [r for r in model if r["likelihood"] == likelihood
                             and r["streams"] == size]
                if not mine or not reference:
                    continue
                ps = np.array([r["ks_state_p"] for r in mine])
                pa = np.array([r["ks_action_p"] for r in mine])
                ks = {k: np.array([r[f"ks_{k}"] for r in mine]) for k in ("state", "action")}
                critical = {k: np.quantile([r[f"ks_{k}"] for r in reference], 0.975) for k in ks}
                over = {k: ks[k] > critical[k] for k in ks}
                either = float(np.mean((ps < 0.05) | (pa < 0.05)))
                corrected = float(np.mean(over["state"] | over["action"]))
                if likelihood == "continuous":  # the misspecified logs' likelihood
                    plot.setdefault(label, []).append((size, either, corrected, len(mine)))
                out.append(f"| {label} | {likelihood} | {size} | {len(mine)} | "
                           f"{np.mean(ps < 0.05):.2f} / {np.mean(pa < 0.05):.2f} / {either:.2f} "
                           f"| {np.mean(over['state']):.2f} / {np.mean(over['action']):.2f} / "
                           f"{corrected:.2f} | {np.mean(ks['state']):.4f} / "
                           f"{np.mean(ks['action']):.4f} |")
    (TABLES / "misspecified.md").write_text("\n".join(out) + "\n")
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.8), sharey=True)
    titles = ("KS p-value < 0.05 (either type)", "size-corrected 5% (either type)")
    for column, (ax, title) in enumerate(zip(axes, titles)):
        for label, pts in plot.items():
            n, raw, corrected, reps = map(np.array, zip(*pts))
            p = raw if column == 0 else corrected
            ax.errorbar(n, p, yerr=1.645 * np.sqrt(np.maximum(p * (1 - p), 1e-4) / reps),
                        marker="o", capsize=3, label=label)
        ax.axhline(0.05, color="k", linewidth=0.8, linestyle="--")
        ax.set_xscale("log")
        ax.set_xlabel("streams in the log (horizon 8 each)")
        ax.set_title(title, fontsize=9)
    axes[0].set_ylabel("share of logs rejected, 90% MC bars\n(continuous likelihood)")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(FIGURES / "misspecification_power.png", dpi=120)
    plt.close(fig)


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _figures(stats: list[dict]) -> None:
    plt = _pyplot()
    params = ["mu_S", "mu_A", "A_SS", "A_SA", "A_AS", "A_AA", "rho", "beta",
              "ratio (mixture)"]
    for what, ylabel in (("rmse", "RMSE / truth"), ("bias", "bias / truth")):
        fig, axes = plt.subplots(3, 3, figsize=(10, 8.5))
        for ax, name in zip(axes.ravel(), params):
            for config in CONFIGS:
                for likelihood, style in zip(LIKELIHOODS, ("-", "--")):
                    mine = [s for s in stats if s["parameter"] == name and s["config"] == config
                            and s["likelihood"] == likelihood]
                    if not mine:
                        continue
                    n = [s["streams"] for s in mine]
                    y = [s[what] / s["truth"] for s in mine]
                    ax.plot(n, y, style, marker="o", label=f"{config}, {likelihood}")
            ax.set_xscale("log")
            if what == "rmse":
                ax.set_yscale("log")
            else:
                ax.axhline(0.0, color="k", linewidth=0.8)
            ax.set_title(name, fontsize=9)
            ax.set_xlabel("streams")
            ax.set_ylabel(ylabel, fontsize=8)
        axes[0, 0].legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(FIGURES / f"{what}.png", dpi=120)
        plt.close(fig)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for ax, likelihood in zip(axes, LIKELIHOODS):
        for config, marker in zip(CONFIGS, ("o", "s")):
            mine = [s for s in stats if s["config"] == config and s["likelihood"] == likelihood
                    and s["streams"] == max(SIZES)]
            if not mine:
                continue
            x = np.arange(len(mine)) + (0.15 if marker == "s" else -0.15)
            ax.errorbar(x, [s["wald_coverage"] for s in mine],
                        yerr=[1.645 * s["wald_coverage_mc"] for s in mine], fmt=marker,
                        capsize=3, label=f"{config}, Wald")
            prof = [(i, s) for i, s in enumerate(mine) if "profile_coverage" in s]
            if prof:
                ax.errorbar([x[i] for i, _ in prof], [s["profile_coverage"] for _, s in prof],
                            yerr=[1.645 * s["profile_coverage_mc"] for _, s in prof],
                            fmt=marker, mfc="none", capsize=3, label=f"{config}, profile")
            ax.set_xticks(np.arange(len(mine)), [s["parameter"] for s in mine], rotation=60,
                          fontsize=8)
        ax.axhline(0.9, color="k", linewidth=0.8)
        ax.set_title(f"{likelihood} likelihood, {max(SIZES)} streams", fontsize=9)
    axes[0].set_ylabel("coverage of the 90% intervals\n(90% Monte Carlo bars)")
    axes[0].legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    fig.savefig(FIGURES / "coverage.png", dpi=120)
    plt.close(fig)


def main() -> None:
    # scipy's OpenBLAS (loaded with scipy.optimize, inside the workers): one thread each; its
    # threads cost more than they give on 8-parameter problems, most of all on a busy machine
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("stage", choices=["replicate", "profiles", "intervals", "model_logs",
                                          "multistart", "misspecified", "bootstrap", "timing",
                                          "summarise"])
    parser.add_argument("--kinds", nargs="+", default=["model", *MISSPECIFIED],
                        choices=["model", *MISSPECIFIED], help="bootstrap: the logs")
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--reps", type=int, default=100)
    parser.add_argument("--logs", type=int, default=39,
                        help="intervals: bootstrap logs per fit (0: Wald intervals only)")
    parser.add_argument("--sizes", type=int, nargs="+", default=list(SIZES))
    parser.add_argument("--likelihoods", nargs="+", default=list(LIKELIHOODS),
                        choices=list(LIKELIHOODS))
    parser.add_argument("--no-profiles", dest="profiles", action="store_false",
                        help="replicate: no profile-likelihood intervals (Wald only)")
    parser.add_argument("--configs", nargs="+", default=list(CONFIGS), choices=list(CONFIGS))
    args = parser.parse_args()
    {"replicate": replicate, "profiles": profiles, "intervals": intervals,
     "model_logs": model_logs, "multistart": multistart,
     "misspecified": misspecified,
     "bootstrap": bootstrap,
     "timing": timing,
     "summarise": summarise}[args.stage](args)


if __name__ == "__main__":
    main()
