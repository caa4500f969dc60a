"""A whole training run: start or resume, train, select, evaluate and write the report.

:func:`train` is what ``python -m oversight_rl.train`` runs. The run folder receives
``config.yaml`` (the composed config), ``metrics/{train,eval,time}.csv``,
``checkpoints/{last,best}.pt``, ``summary.json`` (the selected checkpoint on the final
common-noise paths, in the schema of ``oversight_rl.evaluate``), ``benchmarks.json``,
``final_records.pt`` (per-path records), ``table.md`` (results tables),
``figures/method_comparison.png``, ``figures/illustrative_path.png`` and ``run_info.json``
(seed, versions, commit, timings, selection).
"""

from __future__ import annotations

import importlib
import json
import time
import warnings
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf

from oversight_rl.analysis import report
from oversight_rl.analysis.evaluator import Evaluator
from oversight_rl.envs.factory import EnvSpec
from oversight_rl.run_folder import (
    InvalidRunError,
    read_summary,
    run_metadata,
    run_status,
    status_line,
    write_json,
    write_summary,
)
from oversight_rl.training.build import build
from oversight_rl.training.checkpoint import load_checkpoint, load_policy, resolve_checkpoint
from oversight_rl.training.config import BENCHMARKS, TrainSettings, check_train_config
from oversight_rl.training.loop import TrainResult

RESUME_OVERRIDABLE = ("resume", "stop_after_rollouts", "progress", "threads")


def _resume(cfg: DictConfig) -> tuple[DictConfig, Path, dict]:
    """The saved config, run folder and checkpoint of ``cfg.resume``."""
    path = resolve_checkpoint(cfg.resume, "last.pt")
    checkpoint = load_checkpoint(path)
    saved = OmegaConf.create(checkpoint["config"])
    current = OmegaConf.to_container(cfg, resolve=True)
    ignored = [
        k
        for k in current
        if k not in RESUME_OVERRIDABLE and current[k] != checkpoint["config"].get(k)
    ]
    if ignored:
        warnings.warn(
            f"resume: the run continues with its saved config; the current values of {ignored} "
            "are ignored",
            UserWarning,
            stacklevel=2,
        )
    for key in RESUME_OVERRIDABLE:
        saved[key] = cfg.get(key)
    return saved, path.parent.parent, checkpoint


def final_report(
    cfg: DictConfig,
    settings: TrainSettings,
    run_dir: Path,
    result: TrainResult,
    spec: EnvSpec,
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
    status = run_status(summary, settings.eval.max_invalid_fraction)
    write_summary(run_dir, summary, status)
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
        "",
        "## Objective (90% intervals)",
        "",
        report.method_table(results),
        "",
        "## All statistics",
        "",
        report.detail_table(results),
        "",
    ]
    (run_dir / "table.md").write_text("\n".join(lines))
    if settings.report.figures:
        figures = run_dir / "figures"
        report.plot_method_comparison(results, figures / "method_comparison.png")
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
    print(
        f"\n{policy.name}: {settings.eval.paths} common-noise paths per start, "
        f"seed {settings.eval.seed}\n"
    )
    print(report.method_table(results))
    return summary, status


def train(cfg: DictConfig, run_dir: Path) -> dict | None:
    """Train, select, evaluate and report; returns the final summary (None if stopped early)."""
    wall0 = time.perf_counter()
    checkpoint = None
    if cfg.get("resume"):
        cfg, run_dir, checkpoint = _resume(cfg)
    settings = check_train_config(cfg)
    if settings.threads is not None:
        torch.set_num_threads(settings.threads)
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    OmegaConf.save(cfg, run_dir / "config.yaml", resolve=True)
    resume_step = checkpoint["loop"]["transitions"] if checkpoint is not None else None
    trainer, spec = build(cfg, settings, run_dir, resume_step)
    if checkpoint is not None:
        trainer.restore(checkpoint)
        print(
            f"resuming {run_dir} after {trainer.state.rollouts} rollouts "
            f"({trainer.state.transitions:,} transitions)"
        )
    try:
        result = trainer.run(settings.stop_after_rollouts)
    finally:
        trainer.logger.close()
    seconds = dict(result.state.seconds)
    info = {
        "method": settings.algo.label,
        "algo": settings.algo.name,
        "rollouts": result.state.rollouts,
        "transitions": result.state.transitions,
        "best_transitions": result.state.best_transitions,
        "best_dev_value": result.state.best_value,
        "dev_history": result.state.dev_history,
    }
    if result.stopped:
        info["wall_time_s"] = time.perf_counter() - wall0
        write_json(
            run_dir / "run_info.json",
            run_metadata(settings.seed, status="stopped", training_seconds=seconds, **info),
        )
        print(f"stopped after {result.state.rollouts} rollouts; continue with resume={run_dir}")
        return None
    t0 = time.perf_counter()
    summary, status = final_report(cfg, settings, run_dir, result, spec)
    seconds["final_evaluation_and_report"] = time.perf_counter() - t0
    info["wall_time_s"] = time.perf_counter() - wall0
    write_json(
        run_dir / "run_info.json",
        run_metadata(settings.seed, status="finished", run_status=status,
                     training_seconds=seconds, **info),
    )
    print(f"\nwrote {run_dir / 'summary.json'} ({info['wall_time_s']:.1f} s)")
    if not status["valid"]:
        raise InvalidRunError(f"{run_dir}: {status_line(status)}")
    return summary


