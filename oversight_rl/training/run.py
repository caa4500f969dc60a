"""A whole training run: start or resume, train, select, evaluate and write the report.

:func:`train` is what ``python -m oversight_rl.train`` runs. The run folder receives
``config.yaml`` (the composed config), ``metrics/{train,eval,time}.csv``,
``checkpoints/{last,best}.pt``, ``summary.json`` (the selected checkpoint on the final
common-noise paths, in the schema of ``oversight_rl.evaluate``), ``benchmarks.json``,
``final_records.pt`` (per-path records), ``table.md`` (results tables),
``figures/method_comparison.png``, ``figures/development_curve.png`` (the development
evaluations and the selected checkpoint), ``figures/illustrative_path.png`` and ``run_info.json``
(seed, versions, commit, timings, selection).
"""

from __future__ import annotations

import importlib
import json
import logging
import time
import warnings
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf

from oversight_rl.analysis import report
from oversight_rl.analysis.evaluator import Evaluator
from oversight_rl.analysis.study import configuration_label
from oversight_rl.config import AUTO
from oversight_rl.envs.factory import EnvSpec
from oversight_rl.run_folder import (
    RunInterrupted,
    announce,
    fail_if_invalid,
    git_commit,
    read_summary,
    run_metadata,
    status_line,
    write_json,
    write_summary,
)
from oversight_rl.threads import use_threads
from oversight_rl.training.build import build
from oversight_rl.training.checkpoint import load_checkpoint, load_policy, resolve_checkpoint
from oversight_rl.training.config import BENCHMARKS, TrainSettings, check_train_config
from oversight_rl.training.loop import InterruptGuard, TrainResult

RESUME_OVERRIDABLE = ("resume", "stop_after_transitions", "progress", "threads", "kernel_threads")
log = logging.getLogger(__name__)


def _hydra_job() -> tuple[list[str], dict[str, str]] | None:
    """The command line's overrides and group choices of the current Hydra job, if any."""
    from hydra.core.hydra_config import HydraConfig

    if not HydraConfig.initialized():
        return None
    hc = HydraConfig.get()
    return list(hc.overrides.task), dict(hc.runtime.choices)


def _saved_choices(run_dir: Path) -> dict[str, str] | None:
    """The group choices the run was started with (its ``.hydra/hydra.yaml``), if known."""
    path = run_dir / ".hydra" / "hydra.yaml"
    if not path.is_file():
        return None
    choices = OmegaConf.select(OmegaConf.load(path), "hydra.runtime.choices")
    return None if choices is None else dict(choices)


def resume_conflicts(
    cfg: DictConfig,
    saved: dict,
    overrides: list[str],
    choices: dict[str, str] | None = None,
    saved_choices: dict[str, str] | None = None,
) -> list[str]:
    """The command-line overrides of a resume that differ from the run's saved config.

    Args:
        cfg: the composed config of the resume command.
        saved: the run's saved config.
        overrides: the overrides the user typed (Hydra's ``overrides.task``).
        choices: the resume command's group choices (``experiment``: ``smoke``, ...).
        saved_choices: the group choices the run was started with, if known.

    Returns:
        ``key=value`` of each override that the resumed run ignores.
    """
    from hydra.core.override_parser.overrides_parser import OverridesParser

    current = OmegaConf.to_container(cfg, resolve=True)
    saved_cfg = OmegaConf.create(saved)
    conflicts = []
    for override in OverridesParser.create().parse_overrides(overrides):
        key = override.key_or_group.lstrip("+~")
        if key.split(".")[0] in (*RESUME_OVERRIDABLE, "hydra"):
            continue
        text = override.input_line or key
        if choices is not None and key in choices:  # a group choice (algo=ppo, experiment=smoke)
            if saved_choices is not None and key in saved_choices:
                if saved_choices[key] != choices[key]:
                    conflicts.append(text)
                continue
            if key not in current:  # a global preset such as experiment: cannot tell
                conflicts.append(text)
                continue
        mine = OmegaConf.select(OmegaConf.create(current), key, default=None)
        theirs = OmegaConf.select(saved_cfg, key, default=None)
        if OmegaConf.is_config(mine):
            mine = OmegaConf.to_container(mine)
        if OmegaConf.is_config(theirs):
            theirs = OmegaConf.to_container(theirs)
        if mine != theirs:
            conflicts.append(text)
    return conflicts


def _resume(cfg: DictConfig, overrides: list[str] | None = None,
            choices: dict[str, str] | None = None) -> tuple[DictConfig, Path, dict]:
    """The saved config, run folder and checkpoint of ``cfg.resume``.

    Warns about the overrides that differ from the saved config (``overrides``: the ones the
    user typed; without them, every key of ``cfg`` that differs).
    """
    path = resolve_checkpoint(cfg.resume, "last.pt")
    checkpoint = load_checkpoint(path)
    saved = OmegaConf.create(checkpoint["config"])
    run_dir = path.parent.parent
    if overrides is None:
        current = OmegaConf.to_container(cfg, resolve=True)
        ignored = [
            k
            for k in current
            if k not in RESUME_OVERRIDABLE and current[k] != checkpoint["config"].get(k)
        ]
    else:
        ignored = resume_conflicts(cfg, checkpoint["config"], overrides, choices,
                                   _saved_choices(run_dir))
    if ignored:
        warnings.warn(
            f"resume: the run continues with its saved config; {ignored} differ from it and "
            "are ignored",
            UserWarning,
            stacklevel=2,
        )
    for key in RESUME_OVERRIDABLE:
        saved[key] = cfg.get(key)
    return saved, run_dir, checkpoint


def _auto_resume(cfg: DictConfig, run_dir: Path) -> tuple[DictConfig, dict | None]:
    """``resume=auto``: the run in ``run_dir`` is skipped when it has finished (its summary is
    returned; an invalid one raises), continues from its last checkpoint when it has one, and
    starts otherwise."""
    info = run_dir / "run_info.json"
    if info.exists() and json.loads(info.read_text()).get("status") == "finished":
        log.info("resume=auto: %s has finished; skipped (resume=%s re-runs its report)",
                 run_dir, run_dir)
        return cfg, read_summary(run_dir, "resume=auto")
    cfg = cfg.copy()
    checkpoint = run_dir / "checkpoints" / "last.pt"
    cfg.resume = str(run_dir) if checkpoint.exists() else None
    log.info("resume=auto: %s", f"continuing {run_dir}" if checkpoint.exists() else "a new run")
    return cfg, None


def _learner_line(state: dict[str, float]) -> str:
    """``Learner at the end of training: alpha 0.0123, updates 30656, ...``"""
    return "Learner at the end of training: " + ", ".join(f"{k} {v:.6g}" for k, v in state.items()) + "."


def final_report(
    cfg: DictConfig,
    settings: TrainSettings,
    run_dir: Path,
    result: TrainResult,
    spec: EnvSpec,
    learner_state: dict[str, float] | None = None,
) -> tuple[dict, dict]:
    """Evaluate the selected checkpoint and the benchmarks on fresh paths; write the report.

    Returns:
        The summary of the selected checkpoint and the run's status (valid or not).
    """
    common = {
        "paths": settings.eval.paths,
        "seed": settings.eval.seed,
        "starts": list(settings.eval.starts),
        "progress": settings.eval.progress,
    }
    policy = load_policy(result.best_checkpoint)
    evaluator = Evaluator(spec, filters=policy.filters, **common)
    with torch.random.fork_rng(devices=[]):
        records = evaluator.run(policy)
    summary = evaluator.summarise(records)
    status = write_summary(run_dir, summary, settings.eval.max_invalid_fraction,
                           configuration_label(spec.params))
    torch.save(records, run_dir / "final_records.pt")

    results = {policy.name: summary}
    benchmarks = {}
    for name in settings.report.benchmarks:
        label, target = BENCHMARKS[name]
        module, _, cls = target.rpartition(".")
        bench = getattr(importlib.import_module(module), cls)()
        bench_eval = Evaluator(spec, filters=True, **common)
        benchmarks[label] = bench_eval.summarise(bench_eval.run(bench))
    write_json(run_dir / "benchmarks.json", benchmarks)
    results.update(benchmarks)
    for other in settings.report.compare:
        other = Path(other)
        info = (
            json.loads((other / "run_info.json").read_text())
            if (other / "run_info.json").exists()
            else {}
        )
        results[info.get("method", other.name)] = read_summary(other, "report.compare")

    dev = result.state.dev_history
    selection = {policy.name: {
        "transitions": result.state.transitions,
        "best_transitions": result.state.best_transitions,
        "best_dev_value": result.state.best_value,
        "dev_history": dev,
    }}
    lines = [
        f"# {policy.name}: {result.state.transitions:,} transitions, seed {settings.seed}",
        "",
        status_line(status),
        "",
        (
            f"Selected checkpoint: {result.state.best_transitions:,} transitions, development "
            f"value {result.state.best_value:.4f} (equal-weight mean objective, "
            f"{settings.eval.dev_paths} paths per start, seed {settings.eval.dev_seed})."
        ),
        (
            f"Final evaluation: {settings.eval.paths} common-noise paths per start, seed "
            f"{settings.eval.seed}."
        ),
        *([_learner_line(learner_state)] if learner_state else []),
        "",
        "## Objective (90% intervals)",
        "",
        report.method_table(results),
        "",
        "## All statistics",
        "",
        report.detail_table(results),
        "",
        *(["## Development curve", "", report.selection_table(selection), ""] if dev else []),
    ]
    (run_dir / "table.md").write_text("\n".join(lines))
    if settings.report.figures:
        figures = run_dir / "figures"
        report.plot_method_comparison(results, figures / "method_comparison.png")
        if dev:
            report.plot_development_curves(selection, figures / "development_curve.png")
        traces = report.trace_paths(
            policy,
            spec,
            settings.report.path_start,
            settings.report.path_candidates,
            settings.eval.seed,
            filters=policy.filters,
        )
        index = report.pick_path(traces)
        report.plot_path(
            traces,
            index,
            figures / "illustrative_path.png",
            f"{policy.name}: path {index}, {report.START_LABELS[settings.report.path_start]}",
        )
    log.info(
        "%s: %d common-noise paths per start, seed %d\n%s",
        policy.name, settings.eval.paths, settings.eval.seed, report.method_table(results),
    )
    return summary, status


def train(cfg: DictConfig, run_dir: Path, overrides: list[str] | None = None) -> dict | None:
    """Train, select, evaluate and report; returns the final summary (None if stopped early).

    Args:
        cfg: the composed config.
        run_dir: the run folder (a resumed run's own folder replaces it).
        overrides: the command line's overrides; a resume warns about those that differ from
            the saved config (default: those of the current Hydra job, if any).

    Raises:
        RunInterrupted: on Ctrl-C, after recording the interruption in ``run_info.json``.
    """
    wall0 = time.perf_counter()
    git_commit()  # the commit of the run's start, recorded in run_info.json at its end
    checkpoint = None
    if cfg.get("resume") == AUTO:
        cfg, finished = _auto_resume(cfg, Path(run_dir))
        if finished is not None:
            return finished
    if cfg.get("resume"):
        job = _hydra_job()
        choices = None
        if overrides is None and job is not None:
            overrides, choices = job
        cfg, run_dir, checkpoint = _resume(cfg, overrides, choices)
    settings = check_train_config(cfg)
    use_threads(settings.threads, settings.kernel_threads)
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    OmegaConf.save(cfg, run_dir / "config.yaml", resolve=True)
    resume_step = checkpoint["loop"]["transitions"] if checkpoint is not None else None
    trainer, spec = build(cfg, settings, run_dir, resume_step)
    if checkpoint is not None:
        trainer.restore(checkpoint)
    info = {
        "method": settings.algo.label,
        "algo": settings.algo.name,
        "configuration": configuration_label(settings.env.params),
    }
    with InterruptGuard() as guard:
        trainer.interrupts = guard
        announce(run_dir, f"train {settings.algo.label}")
        if checkpoint is not None:
            log.info(
                "resuming after %s transitions (%d rounds)",
                f"{trainer.state.transitions:,}", trainer.state.rounds,
            )
        try:
            try:
                result = trainer.run(settings.stop_after_transitions)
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
            seconds = dict(result.state.seconds)
            if result.interrupted:
                _interrupted(settings, run_dir, trainer, info, wall0, resumable=True)
            if result.stopped:
                info["wall_time_s"] = time.perf_counter() - wall0
                write_json(
                    run_dir / "run_info.json",
                    run_metadata(settings.seed, status="stopped", training_seconds=seconds,
                                 **info),
                )
                log.info("stopped after %s transitions; continue with: python -m "
                         "oversight_rl.train resume=%s", f"{result.state.transitions:,}", run_dir)
                return None
            t0 = time.perf_counter()
            summary, status = final_report(cfg, settings, run_dir, result, spec,
                                           trainer.learner.final_state())
        except KeyboardInterrupt as err:
            if isinstance(err, RunInterrupted):
                raise
            _interrupted(settings, run_dir, trainer, info, wall0, resumable=False)
    seconds["final_evaluation_and_report"] = time.perf_counter() - t0
    info["wall_time_s"] = time.perf_counter() - wall0
    write_json(
        run_dir / "run_info.json",
        run_metadata(settings.seed, status="finished", run_status=status,
                     training_seconds=seconds, **info),
    )
    log.info("wrote %s (%.1f s)", run_dir / "summary.json", info["wall_time_s"])
    fail_if_invalid(run_dir, status)
    return summary


def _interrupted(settings: TrainSettings, run_dir: Path, trainer, info: dict, wall0: float,
                 resumable: bool) -> None:
    """Record a Ctrl-C in ``run_info.json`` and raise :class:`RunInterrupted` with its line."""
    state = trainer.state
    saved = trainer.saved_transitions
    command = f"python -m oversight_rl.train resume={run_dir}"
    if resumable:
        where = f"saved a resumable checkpoint there; continue with: {command}"
    elif saved is not None:
        where = (f"no consistent state to save, so the resume restarts from the last checkpoint "
                 f"({saved:,} transitions): {command}")
    else:
        where = "no checkpoint was written yet, so there is nothing to resume; start it again"
    info = {
        **info,
        "rounds": state.rounds,
        "transitions": state.transitions,
        "resume_from_transitions": saved,
        "wall_time_s": time.perf_counter() - wall0,
    }
    write_json(
        run_dir / "run_info.json",
        run_metadata(settings.seed, status="interrupted", training_seconds=dict(state.seconds),
                     **info),
    )
    raise RunInterrupted(f"interrupted at {state.transitions:,} transitions; {where}")
