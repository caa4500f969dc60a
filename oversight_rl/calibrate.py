"""Command line: the maximum-likelihood calibration of the incident process from a log.

    python -m oversight_rl.calibrate example=incidents.csv     # writes the example log, exits
    python -m oversight_rl.calibrate data=incidents.csv
    python -m oversight_rl.calibrate data=incidents.csv calibration.level=0.95 \\
        env.params.ai_effort=0.02

The log's format is docs/calibration.md's. ``env.params`` is the model the likelihood uses (its
kernel-fit grid, filter rates and AI-regime effort) and whose other parameters the calibrated
model keeps. The run folder (``outputs/calibrate/<date>``) receives ``table.md`` (estimates,
standard errors, intervals, branching ratios, time-rescaling KS, fit time, warnings),
``summary.json`` (the same and the covariance), ``estimates.csv``, ``figures/qq.png`` and the
parameter file ``conf/env/calibrated.yaml``, which the other commands take as it is:

    python -m oversight_rl.train --config-dir <run>/conf env=calibrated
    python -m oversight_rl.evaluate --config-dir <run>/conf env=calibrated checkpoint=<train run>

A fit that did not converge, or whose log does not identify every parameter, writes the other
files, no parameter file, and exits 1 (``calibration.write_unreliable=true`` writes it with the
reasons in its header).
"""

from __future__ import annotations

if __name__ == "__main__":  # before the imports below, which take seconds
    from oversight_rl.common.console import starting

    starting("calibrate")

import logging
import shutil
from pathlib import Path

from omegaconf import DictConfig

from oversight_rl.app.command import hydra_command
from oversight_rl.calibration.fit import Calibration, CalibrationConfig, calibrate
from oversight_rl.calibration.log import read_log
from oversight_rl.calibration.report import PARAMS_FILE, summary, write_run
from oversight_rl.calibration.simulate import EXAMPLE
from oversight_rl.common.checks import structured
from oversight_rl.common.files import write_json
from oversight_rl.envs.factory import EnvConfig
from oversight_rl.evaluation.summary import InvalidRunError
from oversight_rl.physics.threads import use_threads
from oversight_rl.runs.folder import announce, claim, remove_startup_leftovers
from oversight_rl.runs.record import RunRecord, git_commit

log = logging.getLogger(__name__)


def write_example(path: Path) -> None:
    """Copy the package's example log to ``path`` (refused if a file is there)."""
    if path.exists():
        raise ValueError(f"example: {path} exists; its file is not overwritten: choose another "
                         "path")
    path.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(EXAMPLE, path)
    print(f"wrote the example log {path} ({read_log(path).describe()}: the simulator's "
          f"episodes at the baseline parameters); calibrate it: python -m "
          f"oversight_rl.calibrate data={path}", flush=True)


def run(cfg: DictConfig, run_dir: Path) -> Calibration | None:
    """Calibrate the configured log and write the run folder (refused if it holds another
    run); returns the calibration (None for ``example=<path>``, which writes the example
    log instead).

    Raises:
        InvalidRunError: after writing the run folder, for a fit that did not converge or
            whose log does not identify every parameter (unless
            ``calibration.write_unreliable``).
    """
    if cfg.get("example") is not None:
        write_example(Path(cfg.example))
        remove_startup_leftovers()  # no run: no run folder (its log is empty: print, not log)
        return None
    if cfg.get("data") in (None, ""):
        raise ValueError("data is not set: data=<incident log.csv> (docs/calibration.md; "
                         "example=incidents.csv writes an example log)")
    claim(run_dir)
    settings = structured(CalibrationConfig, cfg.calibration, "calibration")
    base = structured(EnvConfig, cfg.env, "env").params
    settings.check_model(base)
    use_threads(cfg.get("threads"), None)
    incidents = read_log(cfg.data)  # quiet: a refused log leaves no run folder (no log line)
    announce(run_dir, f"calibrate {cfg.data}")
    log.info("%s: %s", cfg.data, incidents.describe())
    fit = calibrate(incidents, base, settings)
    written = write_run(run_dir, fit, str(cfg.data), settings.write_unreliable)
    status = {"valid": not fit.unreliable, "converged": fit.converged,
              "warnings": len(fit.warnings)}
    write_json(run_dir / "summary.json", {"status": status, "method": "calibration",
                                          "data": str(cfg.data), "commit": git_commit(),
                                          **summary(fit)})
    RunRecord.new(run_dir, None, status="finished", method="calibration", data=str(cfg.data),
                  wall_time_s=fit.fit_seconds).write()
    table = (run_dir / "table.md").read_text().split("\nWARNING: ")[0].split("\nNote: ")[0]
    log.info("%s", table.rstrip())
    for note in fit.notes:
        log.info("note: %s", note)
    for warning in fit.warnings:
        log.warning("%s", warning)
    log.info("wrote %s", ", ".join(str(p) for p in written))
    if fit.unreliable and not settings.write_unreliable:
        raise InvalidRunError(f"no parameter file: {'; '.join(fit.unreliable)} (the table is "
                              f"{run_dir / 'table.md'}; calibration.write_unreliable=true "
                              "writes the file with these reasons in its header)")
    if run_dir / PARAMS_FILE in written:
        log.info("parameter file %s: python -m oversight_rl.train --config-dir %s env=calibrated",
                 run_dir / PARAMS_FILE, run_dir / PARAMS_FILE.parent.parent)
    return fit


main = hydra_command("calibrate", run)


if __name__ == "__main__":
    main()
