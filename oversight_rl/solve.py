"""Command line: solve a full-information benchmark HJB by DGM and evaluate its greedy policy.

    python -m oversight_rl.solve benchmark=pure_human
    python -m oversight_rl.solve benchmark=oracle
    python -m oversight_rl.solve benchmark=oracle solve=smoke          # CI budget, seconds
    python -m oversight_rl.solve benchmark=oracle env.params.excitation_scale=1.5

The run folder (Hydra's output directory) receives ``network.pt`` (the selected checkpoint),
``training_curve.csv`` (one row per update), ``dev.csv`` (development evaluations),
``residual_audit.json`` (held-out residual of the selected checkpoint), ``summary.json`` (the
evaluator's schema, per start: the Monte Carlo return of the greedy policy on ``eval.paths``
common-noise paths with ``eval.seed``, the same paths as every other method),
``benchmark.json`` (values with 90% intervals, the network's ``V(0, start)``, residual RMSEs,
timings, command), ``table.md`` and ``run_info.json`` (with ``"method"``: "Oracle" or
"Pure Human"); ``.hydra/`` holds the composed config.

The comparison table and figure of the training entry point pick a solved benchmark up with
``python -m oversight_rl.train ... report.compare=[outputs/solve/oracle/<run>]``; the evaluator
re-evaluates one with ``python -m oversight_rl.evaluate policy=dgm policy.run_dir=<run>``.
"""

from __future__ import annotations

if __name__ == "__main__":  # before the imports below, which take seconds
    from oversight_rl.common.console import starting

    starting("solve")

import csv
import logging
import time
from pathlib import Path

import torch
from omegaconf import DictConfig

from oversight_rl.app.command import hydra_command
from oversight_rl.common.checks import structured
from oversight_rl.common.files import write_json
from oversight_rl.dgm.checkpoint import (
    CHECKPOINT_NAME,
    NetworkSpec,
    build_hjb,
    build_values,
    save_networks,
    start_values,
)
from oversight_rl.dgm.collocation import CollocationSampler
from oversight_rl.dgm.config import LABELS, BenchmarkConfig, SolveConfig
from oversight_rl.dgm.greedy import GreedyHJBPolicy
from oversight_rl.dgm.train import residual_audit, train
from oversight_rl.envs.factory import EnvConfig, EnvSpec, torch_dtype
from oversight_rl.envs.resources import check_solve_memory
from oversight_rl.evaluation.evaluator import EvalConfig, Evaluator
from oversight_rl.evaluation.stats import format_table
from oversight_rl.physics.configurations import configuration_label
from oversight_rl.physics.threads import use_threads
from oversight_rl.runs.finish import finish
from oversight_rl.runs.folder import announce, claim
from oversight_rl.runs.record import command_line

log = logging.getLogger(__name__)


def _valid_means(records: dict[str, dict]) -> dict[str, float]:
    out = {}
    for start, r in records.items():
        valid = ~r["invalid"]
        out[start] = float(r["objective"][valid].mean()) if bool(valid.any()) else float("nan")
    return out


def _write_csv(path: Path, rows: list[dict]) -> None:
    if not rows:
        path.write_text("")
        return
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def solve(cfg: DictConfig, run_dir: Path) -> dict:
    """Solve the configured benchmark, evaluate it and write the run folder (refused if it
    holds another run).

    Returns:
        The content of ``benchmark.json``.
    """
    claim(run_dir)
    eval_settings = structured(EvalConfig, cfg.eval, "eval")
    bench = structured(BenchmarkConfig, cfg.benchmark, "benchmark")
    scfg = structured(SolveConfig, cfg.solve, "solve")  # a dgm.train.TrainConfig too
    check_solve_memory(scfg.batch_size)
    env_spec = EnvSpec.from_config(structured(EnvConfig, cfg.env, "env"))
    if scfg.dev_seed == eval_settings.seed:
        raise ValueError(f"solve.dev_seed={scfg.dev_seed} equals eval.seed; allowed: any other "
                         "integer (checkpoint selection must not see the evaluation paths)")
    use_threads(scfg.threads, scfg.kernel_threads)
    dtype = torch_dtype(scfg.dtype)
    params, recommender = env_spec.params, env_spec.recommender
    collocation = bench.collocation
    wall_start = time.perf_counter()

    hjb = build_hjb(bench.name, params, recommender, scfg.quadrature)
    starts = [s for s in cfg.eval.starts if s in hjb.starts]
    if not starts:
        raise ValueError(f"eval.starts={list(cfg.eval.starts)} has none of the starts of "
                         f"{bench.name}: {list(hjb.starts)}")
    announce(run_dir, f"solve {bench.name}")
    spec = NetworkSpec(bench.name, int(bench.width), int(bench.depth), float(bench.offset))
    with torch.random.fork_rng():
        torch.manual_seed(scfg.seed)
        values = build_values(hjb, spec, dtype)
    sampler = CollocationSampler(params, hjb.rates, collocation, hjb.with_error, dtype)
    policy = GreedyHJBPolicy(hjb, values, int(bench.deploy_quadrature), name=LABELS[bench.name])

    def evaluator(paths: int, seed: int) -> Evaluator:
        return Evaluator(env_spec, paths=paths, seed=seed, starts=starts, progress=False)

    dev = evaluator(int(scfg.dev_paths), int(scfg.dev_seed))
    result = train(hjb, values, sampler, scfg, lambda: _valid_means(dev.run(policy)))

    audit_points = sampler.sample(int(scfg.audit_points), None,
                                  torch.Generator().manual_seed(int(scfg.audit_seed)))
    audit = residual_audit(hjb, list(values), audit_points, int(scfg.audit_quadrature))
    final = evaluator(int(cfg.eval.paths), int(cfg.eval.seed))
    final.progress = bool(cfg.eval.progress)
    eval_start = time.perf_counter()
    records = final.run(policy)
    summary = final.summarise(records)
    eval_seconds = time.perf_counter() - eval_start
    predicted = start_values(hjb, values, starts)
    wall = time.perf_counter() - wall_start

    report = {
        "benchmark": bench.name,
        "label": LABELS[bench.name],
        "value": {s: summary[s]["objective"] for s in starts},
        "network_value": predicted,
        "residual_rmse": {r: a["rmse"] for r, a in audit.items()},
        "selected_update": result.best_update,
        "selected_dev_score": result.best_score,
        "updates": scfg.updates,
        "batch_size": scfg.batch_size,
        "eval": {"paths": int(cfg.eval.paths), "seed": int(cfg.eval.seed)},
        "dev": {"paths": int(scfg.dev_paths), "seed": int(scfg.dev_seed)},
        "seconds_per_update": result.seconds_per_update,
        "train_seconds": result.train_seconds,
        "dev_seconds": result.dev_seconds,
        "eval_seconds": eval_seconds,
        "wall_seconds": wall,
        "threads": torch.get_num_threads(),
    }
    run_dir.mkdir(parents=True, exist_ok=True)
    save_networks(run_dir / CHECKPOINT_NAME, values, spec, params,
                  selected_update=result.best_update, dev=result.dev)
    _write_csv(run_dir / "training_curve.csv", result.curve)
    _write_csv(run_dir / "dev.csv", result.dev)
    write_json(run_dir / "residual_audit.json", audit)
    label = LABELS[bench.name]
    table = format_table({f"{label} / {s}": v for s, v in summary.items()}, markdown=True)
    report["command"] = command_line()
    write_json(run_dir / "benchmark.json", report)
    _print_report(report)
    # "method" labels the run in the training report's comparison (train report.compare=[...])
    finish(run_dir, summary, eval_settings.max_invalid_fraction, table, seed=int(cfg.eval.seed),
           method=label, configuration=configuration_label(params), wall_time_s=wall,
           train_seed=scfg.seed, benchmark=bench.name,
           paths=records if eval_settings.save_paths else None)
    return report


def _print_report(report: dict) -> None:
    lines = [(f"{report['label']}: selected update {report['selected_update']} of "
              f"{report['updates']}, {report['seconds_per_update'] * 1e3:.1f} ms per update")]
    for start, v in report["value"].items():
        lines.append(f"  {start}: Monte Carlo {v['mean']:.4f} [{v['ci_low']:.4f}, "
                     f"{v['ci_high']:.4f}]  network V(0) {report['network_value'][start]:.4f}")
    for regime, rmse in report["residual_rmse"].items():
        lines.append(f"  held-out residual RMSE ({regime}): {rmse:.4f}")
    log.info("\n".join(lines))


main = hydra_command("solve", solve)


if __name__ == "__main__":
    main()
