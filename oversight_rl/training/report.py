"""The final report of a training run: the selected checkpoint and the benchmarks on the final
common-noise paths, the other runs it is compared with, its tables and figures."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from importlib.resources import files
from pathlib import Path

import torch
from hydra.utils import instantiate
from omegaconf import OmegaConf

from oversight_rl.analysis import report
from oversight_rl.common.files import write_json
from oversight_rl.envs.factory import EnvSpec
from oversight_rl.evaluation.evaluator import Evaluator, NetworkEvaluator
from oversight_rl.evaluation.stats import format_network_table, headline
from oversight_rl.evaluation.summary import read_summary
from oversight_rl.runs.record import method_of
from oversight_rl.training.checkpoint import load_policy
from oversight_rl.training.config import BENCHMARKS, TrainSettings
from oversight_rl.training.loop import TrainResult

log = logging.getLogger(__name__)


@dataclass
class FinalReport:
    """What :func:`final_report` measured, for the run's finish."""

    method: str
    summary: dict[str, dict]
    title: str
    table: str
    records: dict[str, dict]


def benchmark_policy(name: str):
    """The policy ``python -m oversight_rl.evaluate policy=<name>`` evaluates (its yaml in
    ``conf/policy/``, instantiated by Hydra)."""
    return instantiate(OmegaConf.load(files("oversight_rl.conf") / "policy" / f"{name}.yaml"))


def _learner_line(state: dict[str, float]) -> str:
    """``Learner at the end of training: alpha 0.0123, updates 30656, ...``"""
    learned = ", ".join(f"{k} {v:.6g}" for k, v in state.items())
    return f"Learner at the end of training: {learned}."


def final_report(
    settings: TrainSettings,
    run_dir: Path,
    result: TrainResult,
    spec: EnvSpec,
    learner_state: dict[str, float] | None = None,
) -> FinalReport:
    """Evaluate the selected checkpoint and the benchmarks on fresh paths; write the per-path
    records, ``benchmarks.json`` and the figures (the finish writes the rest)."""
    common = {
        "paths": settings.eval.paths,
        "seed": settings.eval.seed,
        "starts": list(settings.eval.starts),
        "progress": settings.eval.progress and settings.progress,  # progress=false: no bars
    }
    policy = load_policy(result.best_checkpoint)
    network = "single" not in policy.envs
    evaluator_class = NetworkEvaluator if network else Evaluator
    evaluator = evaluator_class(spec, filters=policy.filters, **common)
    with torch.random.fork_rng(devices=[]):
        records = evaluator.run(policy)
    summary = evaluator.summarise(records)
    torch.save(records, run_dir / "final_records.pt")

    results = {policy.name: summary}
    benchmarks = {}
    for name in settings.report.benchmarks:
        bench = benchmark_policy(name)
        bench_eval = evaluator_class(spec, filters=True, **common)
        benchmarks[BENCHMARKS[name]] = bench_eval.summarise(bench_eval.run(bench))
    write_json(run_dir / "benchmarks.json", benchmarks)
    results.update(benchmarks)
    for other in settings.report.compare:
        other = Path(other)
        results[method_of(other, "report.compare")] = read_summary(other, "report.compare")

    if network:  # the tables read a network's headline statistics; its own tables follow
        details = format_network_table({f"{m} / {report.START_LABELS[s]}": v
                                        for m, summary in results.items()
                                        for s, v in summary.items()})
        results = {m: {s: headline(v) for s, v in summary.items()}
                   for m, summary in results.items()}
    else:
        details = report.detail_table(results)
    state = result.state
    dev = state.dev_history
    selection = {policy.name: {
        "transitions": state.transitions,
        "best_transitions": state.best_transitions,
        "best_dev_value": state.best_value,
        "dev_history": dev,
    }}
    lines = [
        (
            f"Selected checkpoint: {state.best_transitions:,} transitions, development "
            f"value {state.best_value:.4f} (equal-weight mean objective, "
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
        details,
        *(["", "## Development curve", "", report.selection_table(selection)] if dev else []),
    ]
    if settings.report.figures:
        figures = run_dir / "figures"
        report.plot_method_comparison(
            results, figures / "method_comparison.png",
            report.NETWORK_COMPARISON if network else report.COMPARISON,
        )
        if dev:
            report.plot_development_curves(selection, figures / "development_curve.png")
    if settings.report.figures and not network:  # one agent's path, drawn
        figures = run_dir / "figures"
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
    title = f"# {policy.name}: {state.transitions:,} transitions, seed {settings.seed}"
    return FinalReport(policy.name, summary, title, "\n".join(lines), records)
