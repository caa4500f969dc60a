"""A whole training run: start or resume, train, select, evaluate and write the report.

:func:`train` is what ``python -m oversight_rl.train`` runs. The run folder receives
``config.yaml`` (the composed config), ``metrics/{train,eval,time}.csv``,
``checkpoints/{last,best}.pt``, ``summary.json`` (the selected checkpoint on the final
common-noise paths, in the schema of ``oversight_rl.evaluate``), ``benchmarks.json``,
``final_records.pt`` (per-path records), ``table.md`` (results tables),
``figures/method_comparison.png``, ``figures/development_curve.png`` (the development
evaluations and the selected checkpoint), ``figures/illustrative_path.png`` and ``run_info.json``
(seed, versions, commit, timings, selection, and its status: ``finished``, ``stopped``,
``interrupted`` after Ctrl-C, ``terminated`` after SIGTERM).
"""

from __future__ import annotations

import logging
import signal
import time
from pathlib import Path
from typing import NoReturn

from omegaconf import DictConfig, OmegaConf

from oversight_rl.physics.configurations import configuration_label
from oversight_rl.physics.threads import use_threads
from oversight_rl.runs.finish import finish
from oversight_rl.runs.folder import AUTO, announce, claim
from oversight_rl.runs.record import RunRecord, git_commit
from oversight_rl.runs.stop import STATUS, InterruptGuard, RunInterrupted
from oversight_rl.training.build import build
from oversight_rl.training.config import TrainSettings, check_train_config
from oversight_rl.training.loop import Trainer
from oversight_rl.training.report import final_report
from oversight_rl.training.resume import auto_resume, resume, resume_command

log = logging.getLogger(__name__)


def train(cfg: DictConfig, run_dir: Path, overrides: list[str] | None = None) -> dict | None:
    """Train, select, evaluate and report; returns the final summary (None if stopped early).

    Args:
        cfg: the composed config.
        run_dir: the run folder (a resumed run's own folder replaces it); a fresh run refuses
            one that holds another run.
        overrides: the command line's overrides; a resume warns about those that differ from
            the saved config (default: those of the current Hydra job, if any).

    Raises:
        RunInterrupted: on Ctrl-C or SIGTERM, after recording the stop in ``run_info.json``.
    """
    wall0 = time.perf_counter()
    git_commit()  # the commit of the run's start, recorded in run_info.json at its end
    checkpoint = None
    if not cfg.get("resume"):
        claim(run_dir, f"another hydra.run.dir, or continue it with resume={run_dir}")
    if cfg.get("resume") == AUTO:
        cfg, finished = auto_resume(cfg, Path(run_dir))
        if finished is not None:
            return finished
    if cfg.get("resume"):
        cfg, run_dir, checkpoint = resume(cfg, overrides)
    settings = check_train_config(cfg)
    use_threads(settings.threads, settings.kernel_threads)
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    OmegaConf.save(cfg, run_dir / "config.yaml", resolve=True)
    resume_step = checkpoint["loop"]["transitions"] if checkpoint is not None else None
    log.info("train %s: building the simulator, the learner and its collector (the "
             "recommender solved or loaded)", settings.algo.label)
    trainer, spec = build(cfg, settings, run_dir, resume_step)
    if checkpoint is not None:
        trainer.restore(checkpoint)
    info = {
        "method": settings.algo.label,
        "algo": settings.algo.name,
        "configuration": configuration_label(settings.env.params),
    }
    with InterruptGuard() as guard:
        announce(run_dir, f"train {settings.algo.label}")
        if checkpoint is not None:
            log.info(
                "resuming after %s transitions (%d rounds)",
                f"{trainer.state.transitions:,}", trainer.state.rounds,
            )
        try:
            try:
                result = trainer.run(settings.stop_after_transitions, guard)
            finally:
                trainer.logger.close()
            info.update(
                rounds=result.state.rounds,
                transitions=result.state.transitions,
                best_transitions=result.state.best_transitions,
                best_dev_value=result.state.best_value,
                dev_history=result.state.dev_history,
                learner_state=trainer.learner.final_state(),
            )
            if result.interrupted:
                _stopped_by_signal(guard, settings, run_dir, trainer, info, wall0, resumable=True)
            seconds = dict(result.state.seconds)
            if result.stopped:
                info["wall_time_s"] = time.perf_counter() - wall0
                RunRecord.new(run_dir, settings.seed, status="stopped",
                              training_seconds=seconds, **info).write()
                log.info("stopped after %s transitions; continue with: %s",
                         f"{result.state.transitions:,}", resume_command(run_dir))
                return None
            t0 = time.perf_counter()
            final = final_report(settings, run_dir, result, spec, trainer.learner.final_state())
            seconds["final_evaluation_and_report"] = time.perf_counter() - t0
            info["wall_time_s"] = time.perf_counter() - wall0
            finish(run_dir, final.summary, settings.eval.max_invalid_fraction, final.table,
                   title=final.title, seed=settings.seed, training_seconds=seconds,
                   paths=final.records if settings.eval.save_paths else None,
                   paths_seed=settings.eval.seed, **info)
            return final.summary
        except KeyboardInterrupt as err:
            if isinstance(err, RunInterrupted):
                raise
            _stopped_by_signal(guard, settings, run_dir, trainer, info, wall0, resumable=False)


def _stopped_by_signal(guard: InterruptGuard, settings: TrainSettings, run_dir: Path,
                       trainer: Trainer, info: dict, wall0: float, resumable: bool) -> NoReturn:
    """Record a Ctrl-C or SIGTERM in ``run_info.json`` and raise :class:`RunInterrupted` with
    its line."""
    state = trainer.state
    saved = trainer.saved_transitions
    command = resume_command(run_dir)
    if resumable:
        where = f"saved a resumable checkpoint there; continue with: {command}"
    elif saved is not None:
        where = (f"no consistent state to save, so the resume restarts from the last checkpoint "
                 f"({saved:,} transitions): {command}")
    else:
        where = "no checkpoint was written yet, so there is nothing to resume; start it again"
    signum = guard.signum or signal.SIGINT
    status = STATUS[signum]
    info = {
        **info,
        "rounds": state.rounds,
        "transitions": state.transitions,
        "resume_from_transitions": saved,
        "wall_time_s": time.perf_counter() - wall0,
    }
    RunRecord.new(run_dir, settings.seed, status=status, training_seconds=dict(state.seconds),
                  **info).write()
    raise RunInterrupted(f"{status} at {state.transitions:,} transitions; {where}", signum)
