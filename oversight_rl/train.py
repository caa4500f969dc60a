"""Command line: train a learner, select its checkpoint, evaluate it and write its report.

    python -m oversight_rl.train                                  # Hawkes-PPO, paper budget
    python -m oversight_rl.train algo=ppo                         # PPO without filters
    python -m oversight_rl.train experiment=smoke                 # a first look (seconds)
    python -m oversight_rl.train logger=wandb                     # also W&B (offline)
    python -m oversight_rl.train resume=outputs/train/hawkes_ppo/<date>   # continue a run

The run folder (Hydra's output directory, or the resumed run's folder) receives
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

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from oversight_rl import report
from oversight_rl.algorithms import make_learner
from oversight_rl.config import model_params, torch_dtype
from oversight_rl.evaluation import Evaluator, make_env
from oversight_rl.recommender import NominalRecommender
from oversight_rl.run_folder import run_metadata, write_json
from oversight_rl.training.checkpoint import load_checkpoint, load_policy, resolve_checkpoint
from oversight_rl.training.collector import RolloutCollector
from oversight_rl.training.config import (
    BENCHMARKS,
    TrainSettings,
    check_train_config,
    control_high,
    register_train_configs,
)
from oversight_rl.training.loggers import MetricLogger
from oversight_rl.training.loop import Trainer, TrainResult

register_train_configs()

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


def build(cfg: DictConfig, settings: TrainSettings, run_dir: Path, resume_step: int | None):
    """Environment, learner, collector, development evaluator, logger and trainer."""
    params = model_params(cfg.env)
    dtype, device = torch_dtype(cfg.env.dtype), cfg.env.device
    torch.manual_seed(settings.seed)
    recommender = NominalRecommender(params)
    env = make_env(
        params,
        settings.collector.envs,
        "split",
        filters=settings.algo.filters,
        seed=settings.seed,
        dtype=dtype,
        device=device,
        recommender=recommender,
        max_reported_incidents=cfg.env.max_reported_incidents,
    )
    observation_dim = int(env.observation_spec["observation"].shape[-1])
    learner = make_learner(cfg.algo, cfg.model, observation_dim, control_high(params))
    collector = RolloutCollector(
        env,
        learner.collection_policy,
        settings.collector.decisions_per_rollout,
        learner.rollout_keys,
    )
    dev = Evaluator(
        params,
        paths=settings.eval.dev_paths,
        seed=settings.eval.dev_seed,
        starts=list(settings.eval.starts),
        filters=learner.filters,
        dtype=dtype,
        device=device,
        recommender=recommender,
        max_reported_incidents=cfg.env.max_reported_incidents,
        progress=False,
    )
    config = OmegaConf.to_container(cfg, resolve=True)
    logger = MetricLogger(
        run_dir, settings.logger, f"{settings.algo.name}_{run_dir.name}", config, resume_step
    )
    header = {
        "config": config,
        "observation_dim": observation_dim,
        "control_high": list(control_high(params)),
    }
    trainer = Trainer(
        learner,
        collector,
        dev,
        logger,
        run_dir,
        settings.collector.rollouts,
        settings.eval.dev_interval,
        settings.checkpoint_every_rollouts,
        header,
        settings.progress,
    )
    return trainer, recommender


def final_report(
    cfg: DictConfig,
    settings: TrainSettings,
    run_dir: Path,
    result: TrainResult,
    recommender: NominalRecommender,
) -> dict:
    """Evaluate the selected checkpoint and the benchmarks on fresh paths; write the report."""
    params = model_params(cfg.env)
    common = {
        "paths": settings.eval.paths,
        "seed": settings.eval.seed,
        "starts": list(settings.eval.starts),
        "dtype": torch_dtype(cfg.env.dtype),
        "device": cfg.env.device,
        "recommender": recommender,
        "max_reported_incidents": cfg.env.max_reported_incidents,
        "progress": settings.eval.progress,
    }
    policy = load_policy(result.best_checkpoint)
    evaluator = Evaluator(params, filters=policy.filters, **common)
    with torch.random.fork_rng(devices=[]):
        records = evaluator.run(policy)
    summary = evaluator.summarise(records)
    write_json(run_dir / "summary.json", summary)
    torch.save(records, run_dir / "final_records.pt")

    results = {policy.name: summary}
    benchmarks = {}
    for name in settings.report.benchmarks:
        label, target = BENCHMARKS[name]
        module, _, cls = target.rpartition(".")
        bench = getattr(importlib.import_module(module), cls)()
        bench_eval = Evaluator(params, filters=True, **common)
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
        results[info.get("method", other.name)] = json.loads((other / "summary.json").read_text())

    lines = [
        f"# {policy.name}: {result.state.transitions:,} transitions, seed {settings.seed}",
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
            params,
            settings.report.path_start,
            settings.report.path_candidates,
            settings.eval.seed,
            filters=policy.filters,
            recommender=recommender,
            dtype=torch_dtype(cfg.env.dtype),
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
    return summary


def train(cfg: DictConfig, run_dir: Path) -> dict | None:
    """Train, select, evaluate and report; returns the final summary (None if stopped early)."""
    wall0 = time.perf_counter()
    checkpoint = None
    if cfg.get("resume"):
        cfg, run_dir, checkpoint = _resume(cfg)
    settings = check_train_config(cfg)
    if cfg.get("threads"):
        torch.set_num_threads(int(cfg.threads))
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    OmegaConf.save(cfg, run_dir / "config.yaml", resolve=True)
    resume_step = checkpoint["loop"]["transitions"] if checkpoint is not None else None
    trainer, recommender = build(cfg, settings, run_dir, resume_step)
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
    summary = final_report(cfg, settings, run_dir, result, recommender)
    seconds["final_evaluation_and_report"] = time.perf_counter() - t0
    info["wall_time_s"] = time.perf_counter() - wall0
    write_json(
        run_dir / "run_info.json",
        run_metadata(settings.seed, status="finished", training_seconds=seconds, **info),
    )
    print(f"\nwrote {run_dir / 'summary.json'} ({info['wall_time_s']:.1f} s)")
    return summary


@hydra.main(version_base="1.3", config_path="pkg://oversight_rl.conf", config_name="train")
def main(cfg: DictConfig) -> None:
    train(cfg, Path(HydraConfig.get().runtime.output_dir))


if __name__ == "__main__":
    main()
