"""What a calibration writes: the estimates table, its JSON summary, the time-rescaling QQ
figure and the parameter file that ``train``, ``evaluate`` and ``solve`` take as it is
(``--config-dir <run>/conf env=calibrated``). ``summary.json`` writes a non-finite number as
the string ``"inf"``, ``"-inf"`` or ``"nan"`` (JSON has none; ``float`` reads each back), so an
infinite value (an open profile end, the power law's ratio at ``beta <= 1``) and a missing one
(no standard error) stay apart, as in ``estimates.csv``."""

from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path

import numpy as np

from oversight_rl.calibration.fit import Calibration
from oversight_rl.calibration.likelihood import PARAMETERS, SYMBOLS
from oversight_rl.common.files import non_finite_as

PARAMS_FILE = Path("conf") / "env" / "calibrated.yaml"  # inside the run folder


def json_numbers(value):
    """``value`` with each non-finite float as the string ``"inf"``, ``"-inf"`` or ``"nan"``."""
    return non_finite_as(value, str)


def summary(fit: Calibration) -> dict:
    """The JSON-safe content of ``summary.json`` (after its status), non-finite numbers as
    strings (:func:`json_numbers`)."""
    return json_numbers({
        "level": fit.level,
        "log": {"streams": fit.streams, "observed_time": fit.observed_time,
                "incidents": dict(zip(("state", "action"), fit.incidents))},
        "estimates": {name: fit.estimates[name].as_dict() for name in PARAMETERS},
        "at_bound": fit.at_bound,
        "unidentified": fit.unidentified,
        "covariance": {"parameters": list(PARAMETERS), "matrix": fit.covariance.tolist()},
        "branching_ratio": {k: v.as_dict() for k, v in fit.branching.items()},
        "goodness_of_fit": fit.goodness,
        "log_likelihood": fit.log_likelihood,
        "fit_seconds": fit.fit_seconds,
        "optimiser": {"converged": fit.converged, "message": fit.optimiser,
                      "iterations": fit.iterations},
        "warnings": fit.warnings,
        "unreliable": fit.unreliable,
        "notes": fit.notes,
    })


def table(fit: Calibration) -> str:
    """The markdown of ``table.md``: estimates, branching ratios, KS and the fit."""
    pct = f"{100 * fit.level:g}%"
    n_s, n_a = fit.incidents
    state = "converged" if fit.converged else "NOT CONVERGED"
    boot = next((g["bootstrap_logs"] for g in fit.goodness.values() if "bootstrap_logs" in g), 0)
    boot_head = f" {pct} bootstrap-t interval ({boot} logs) |" if boot else ""
    lines = [(f"{fit.streams} streams, {fit.observed_time:g} time units, {n_s} state and {n_a} "
              f"action incidents; fitted in {fit.fit_seconds:.2f} s ({fit.iterations} "
              f"iterations, {state})"), "",
             (f"| parameter | field | estimate | standard error | {pct} Wald interval | "
              f"{pct} profile-likelihood interval |{boot_head}"),
             "|---|---|---|---|---|---|" + ("---|" if boot else "")]

    def boot_cell(e) -> str:
        return f" [{e.bootstrap_low:.4f}, {e.bootstrap_high:.4f}] |" if boot else ""

    for symbol, name in zip(SYMBOLS, PARAMETERS):
        e = fit.estimates[name]
        bound = (" (at its bound)" if name in fit.at_bound else
                 " (not identified: the optimiser's start)" if name in fit.unidentified else "")
        profile = ("" if np.isnan(e.profile_low) else
                   f"[{e.profile_low:.4f}, {e.profile_high:.4f}]")
        lines.append(f"| {symbol} | {name} | {e.value:.4f}{bound} | {e.se:.4f} | "
                     f"[{e.low:.4f}, {e.high:.4f}] | {profile} |{boot_cell(e)}")
    labels = {"power_law": "branching ratio (power law: rho(A) / (rho (beta - 1)))",
              "mixture": "branching ratio (fitted mixture: rho(A) sum_k w_k / beta_k)"}
    for key, b in fit.branching.items():
        lines.append(f"| {labels[key]} | | {b.value:.4f} | {b.se:.4f} | "
                     f"[{b.low:.4f}, {b.high:.4f}] (delta method, log scale) | |{boot_cell(b)}")
    extra = f" bootstrap p-value ({boot} logs) |" if boot else ""
    lines += ["", f"| time-rescaling check | KS statistic | p-value |{extra} gaps |",
              "|---|---|---|" + ("---|" if boot else "") + "---|"]
    for name, g in fit.goodness.items():
        cell = f" {g.get('bootstrap_p_value', math.nan):.4f} |" if boot else ""
        lines.append(f"| {name} incidents | {g['ks']:.4f} | {g['p_value']:.4f} |{cell} "
                     f"{g['gaps']} |")
    lines += ["", *(f"WARNING: {w}" for w in fit.warnings), *(f"Note: {n}" for n in fit.notes)]
    return "\n".join(lines).rstrip() + "\n"


def write_estimates_csv(path: Path, fit: Calibration) -> None:
    with path.open("w", newline="") as handle:
        out = csv.writer(handle)
        out.writerow(["parameter", "field", "estimate", "se", "wald_low", "wald_high",
                      "profile_low", "profile_high", "bootstrap_low", "bootstrap_high",
                      "at_bound"])
        for symbol, name in zip(SYMBOLS, PARAMETERS):
            e = fit.estimates[name]
            out.writerow([symbol, name, e.value, e.se, e.low, e.high, e.profile_low,
                          e.profile_high, e.bootstrap_low, e.bootstrap_high, name in fit.at_bound])
        for key, b in fit.branching.items():
            out.writerow([f"branching_ratio_{key}", "", b.value, b.se, b.low, b.high, "", "",
                          b.bootstrap_low, b.bootstrap_high, False])


def qq_figure(path: Path, fit: Calibration) -> None:
    """The time-rescaling QQ plot per type: the sorted ``u = 1 - exp(-gap)`` against the
    uniform quantiles, with the KS test's 95% band."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9, 4.4))
    for ax, (name, u) in zip(axes, fit.rescaled.items()):
        n = len(u)
        ax.plot([0, 1], [0, 1], color="k", linewidth=0.8)
        if n:
            q = (np.arange(1, n + 1) - 0.5) / n
            band = 1.358 / np.sqrt(n)
            ax.fill_between([0, 1], [-band, 1 - band], [band, 1 + band], color="0.85",
                            label="KS 95% band")
            ax.plot(q, np.sort(u), color="C0", linewidth=1.2, label="rescaled gaps")
        g = fit.goodness[name]
        ax.set_title(f"{name} incidents: KS {g['ks']:.3f}, p = {g['p_value']:.3f} (n = {n})",
                     fontsize=9)
        ax.set_xlabel("uniform quantile")
        ax.set_ylabel("1 - exp(-rescaled gap), sorted")
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1)
        if n:
            ax.legend(loc="upper left", fontsize=8)
    fig.suptitle("time-rescaling check (gaps of the compensator between incidents, "
                 "unit exponential under the model)", fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def params_yaml(fit: Calibration, source: str) -> str:
    """The ``env`` option ``calibrated``: the ``env`` schema with every ``ModelParams`` field
    of the fitted model (``source`` names the log in its header, and the header says why the
    estimates are not a model when they are not: written only on request)."""
    lines = [f"# the incident process calibrated from {source} (python -m oversight_rl.calibrate);",
             "# use with: python -m oversight_rl.train --config-dir <this run>/conf env=calibrated"]
    if fit.unreliable:
        lines += ["# UNRELIABLE, written on request (calibration.write_unreliable=true):",
                  *(f"#   {reason}" for reason in fit.unreliable)]
    lines += ["defaults:", "  - baseline", "  - _self_", "", "params:"]
    for name, value in dataclasses.asdict(fit.params).items():
        lines.append(f"  {name}: {_yaml_value(value)}")
    return "\n".join(lines) + "\n"


def _yaml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    text = repr(value)
    if isinstance(value, float) and "e" in text and "." not in text:
        text = text.replace("e", ".0e")  # YAML reads 1e-05 as a string, 1.0e-05 as a float
    return text


def write_run(run_dir: Path, fit: Calibration, source: str, write_unreliable: bool = False
              ) -> list[Path]:
    """Write the calibration's files into ``run_dir``; returns them (the parameter file only
    when the fitted process is not explosive, and when the fit is reliable or
    ``write_unreliable``)."""
    run_dir.mkdir(parents=True, exist_ok=True)
    written = [run_dir / "table.md", run_dir / "estimates.csv", run_dir / "figures" / "qq.png"]
    written[0].write_text(table(fit))
    write_estimates_csv(written[1], fit)
    qq_figure(written[2], fit)
    if fit.params is not None and (write_unreliable or not fit.unreliable):
        path = run_dir / PARAMS_FILE
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(params_yaml(fit, source))
        written.append(path)
    return written
