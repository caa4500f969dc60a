"""Command line: the maximum-likelihood calibration of the incident process from a log.

    python -m oversight_rl.calibrate data=incidents.csv
    python -m oversight_rl.calibrate data=incidents.csv calibration.level=0.95 env.params.ai_effort=0.02

The log's format is docs/calibration.md's. ``env.params`` is the model the likelihood uses (its
kernel-fit grid, filter rates and AI-regime effort) and whose other parameters the calibrated
model keeps. The run folder (``outputs/calibrate/<date>``) receives ``table.md`` (estimates,
standard errors, intervals, branching ratios, time-rescaling KS, fit time, warnings),
``summary.json`` (the same and the covariance), ``estimates.csv``, ``figures/qq.png`` and the
parameter file ``conf/env/calibrated.yaml``, which the other commands take as it is:

    python -m oversight_rl.train --config-dir <run>/conf env=calibrated
    python -m oversight_rl.evaluate --config-dir <run>/conf env=calibrated checkpoint=<train run>
"""

from __future__ import annotations

if __name__ == "__main__":  # before the imports below, which take seconds
    from oversight_rl.common.console import starting

    starting("calibrate")

import logging
from pathlib import Path

from omegaconf import DictConfig

from oversight_rl.app.command import hydra_command
from oversight_rl.calibration.fit import Calibration, CalibrationConfig, calibrate
from oversight_rl.calibration.log import read_log
from oversight_rl.calibration.report import PARAMS_FILE, summary, write_run
from oversight_rl.common.checks import structured
from oversight_rl.common.files import write_json
from oversight_rl.envs.factory import EnvConfig
from oversight_rl.physics.threads import use_threads
from oversight_rl.runs.folder import announce, claim
from oversight_rl.runs.record import RunRecord, git_commit

log = logging.getLogger(__name__)


def run(cfg: DictConfig, run_dir: Path) -> Calibration:
    """Calibrate the configured log and write the run folder (refused if it holds another
    run); returns the calibration."""
    claim(run_dir)
    settings = structured(CalibrationConfig, cfg.calibration, "calibration")
    base = structured(EnvConfig, cfg.env, "env").params
    use_threads(cfg.get("threads"), None)
    incidents = read_log(cfg.data)
    announce(run_dir, f"calibrate {cfg.data}")
    log.info("%s: %s", cfg.data, incidents.describe())
    fit = calibrate(incidents, base, settings)
    written = write_run(run_dir, fit, str(cfg.data))
    status = {"valid": fit.converged, "converged": fit.converged, "warnings": len(fit.warnings)}
    write_json(run_dir / "summary.json", {"status": status, "method": "calibration",
                                          "data": str(cfg.data), "commit": git_commit(),
                                          **summary(fit)})
    RunRecord.new(run_dir, None, status="finished", method="calibration", data=str(cfg.data),
                  wall_time_s=fit.fit_seconds).write()
    table = (run_dir / "table.md").read_text().split("\nWARNING: ")[0]
    log.info("%s", table.rstrip())
    for warning in fit.warnings:
        log.warning("%s", warning)
    if fit.params is not None:
        conf = run_dir / PARAMS_FILE.parent.parent
        log.info("parameter file %s: python -m oversight_rl.train --config-dir %s env=calibrated",
                 run_dir / PARAMS_FILE, conf)
    log.info("wrote %s", ", ".join(str(p) for p in written))
    return fit


main = hydra_command("calibrate", run)


if __name__ == "__main__":
    main()
