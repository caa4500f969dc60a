"""Hydra schemas of the training entry point, and the start-up validation of a training config.

Groups of ``conf/train.yaml`` (BenchMARL's layout): ``env`` and ``eval`` (shared with
``oversight_rl.evaluate``; ``eval=training`` adds the development evaluation), ``algo``
(``hawkes_ppo``, ``ppo``), ``model`` (``mlp``), ``collector`` (``default``), ``logger`` (``csv``,
``wandb``, ``tensorboard``), ``report`` (``default``) and ``experiment`` (``paper``, ``smoke``:
``# @package _global_`` budget presets). The defaults live in the dataclasses below and in the
learners' config classes; the yaml files hold only choices.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig

from oversight_rl.algorithms import LEARNERS
from oversight_rl.algorithms.base import check_range, dataclass_from
from oversight_rl.algorithms.ppo import PPOConfig, check_ppo_config
from oversight_rl.config import (
    STARTS,
    EvalConfig,
    check_eval_config,
    model_params,
    register_configs,
)
from oversight_rl.models.policy import ModelConfig, check_model_config
from oversight_rl.params import ModelParams
from oversight_rl.training.loggers import LoggerConfig, check_logger_config


@dataclass
class CollectorConfig:
    """Data collection: parallel environments (half Human, half AI starts), decisions per
    rollout and the training budget in transitions (rollouts = ceil(budget / rollout size))."""

    envs: int = 1024
    decisions_per_rollout: int = 32
    total_transitions: int = 15_728_640

    @property
    def rollout_size(self) -> int:
        return self.envs * self.decisions_per_rollout

    @property
    def rollouts(self) -> int:
        return -(-self.total_transitions // self.rollout_size)


@dataclass
class TrainEvalConfig(EvalConfig):
    """Final evaluation (the :class:`EvalConfig` fields) plus the development evaluation that
    selects the checkpoint: every ``dev_interval`` transitions, ``dev_paths`` paths per start
    with ``dev_seed``, deterministic policy."""

    dev_paths: int = 1024
    dev_seed: int = 1
    dev_interval: int = 786_432


@dataclass
class ReportConfig:
    """What the run's report holds besides the learned policy's results.

    ``benchmarks``: benchmark policies evaluated on the final-evaluation paths (names of
    :data:`BENCHMARKS`); ``compare``: other run folders whose ``summary.json`` joins the method
    comparison; ``path_start`` and ``path_candidates``: the illustrative path is the first of
    that many final-evaluation paths from that start on which the policy switches (path 0 if none).
    """

    figures: bool = True
    benchmarks: list[str] = field(default_factory=lambda: ["pure_ai"])
    compare: list[str] = field(default_factory=list)
    path_start: str = "ai_start"
    path_candidates: int = 64


def control_high(params: ModelParams) -> tuple[float, float, float]:
    """Upper bounds ``(a_max, e_max, nu_max)`` of the physical controls."""
    return (params.action_max, params.effort_max, params.switch_rate_max)


BENCHMARKS = {"pure_ai": ("Pure AI", "oversight_rl.policies.PureAIPolicy")}


@dataclass
class TrainSettings:
    """A validated training config, as typed objects."""

    algo: PPOConfig
    model: ModelConfig
    collector: CollectorConfig
    eval: TrainEvalConfig
    logger: LoggerConfig
    report: ReportConfig
    seed: int
    stop_after_rollouts: int | None
    checkpoint_every_rollouts: int
    progress: bool


def register_train_configs() -> None:
    """Register the schemas of the training groups (and those of ``oversight_rl.evaluate``)."""
    register_configs()
    cs = ConfigStore.instance()
    cs.store(group="eval", name="training", node=TrainEvalConfig)
    cs.store(group="algo", name="ppo_schema", node=PPOConfig)
    cs.store(group="model", name="mlp", node=ModelConfig)
    cs.store(group="collector", name="collector_schema", node=CollectorConfig)
    cs.store(group="logger", name="logger_schema", node=LoggerConfig)
    cs.store(group="report", name="default", node=ReportConfig)


def _int(name: str, value, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ValueError(f"{name}={value!r} is out of range; allowed: integers >= {low}")
    return value


def check_comparable(folder: Path, paths: int) -> None:
    """A ``report.compare`` run must exist and be evaluated on the same number of common-noise
    paths per start as this run (else its numbers are not paired with ours)."""
    summary = folder / "summary.json"
    if not summary.is_file():
        raise ValueError(f"report.compare: {folder} has no summary.json")
    theirs = {s["n_paths"] + s["invalid_paths"] for s in json.loads(summary.read_text()).values()}
    if theirs != {paths}:
        raise ValueError(
            f"report.compare: {folder} was evaluated on {sorted(theirs)} paths per start, this "
            f"run on eval.paths={paths}; compare runs evaluated on the same common-noise paths"
        )


def check_train_config(cfg: DictConfig) -> TrainSettings:
    """Validate a composed training config at start-up.

    Every error is a ``ValueError`` naming the field and its allowed range (an unknown
    ``algo=...`` choice is already refused by Hydra, which lists the available ones).

    Returns:
        The typed settings.
    """
    learner = cfg.algo.get("learner", "ppo")
    if learner not in LEARNERS:
        raise ValueError(f"algo.learner={learner!r} is unknown; allowed: {sorted(LEARNERS)}")
    schema, _ = LEARNERS[learner]
    algo = dataclass_from(schema, cfg.algo, "algo")
    collector = dataclass_from(CollectorConfig, cfg.collector, "collector")
    evaluation = dataclass_from(TrainEvalConfig, cfg.eval, "eval")
    model = dataclass_from(ModelConfig, cfg.model, "model")
    logger = dataclass_from(LoggerConfig, cfg.logger, "logger")
    report = dataclass_from(ReportConfig, cfg.report, "report")

    envs = _int("collector.envs", collector.envs, 2)
    if envs % 2:
        raise ValueError(
            f"collector.envs={envs} is out of range; allowed: even integers >= 2 "
            "(exactly half Human starts and half AI starts)"
        )
    _int("collector.decisions_per_rollout", collector.decisions_per_rollout, 1)
    total = _int("collector.total_transitions", collector.total_transitions, 1)
    if total < collector.rollout_size:
        raise ValueError(
            f"collector.total_transitions={total} is out of range; allowed: >= one rollout of "
            f"collector.envs x collector.decisions_per_rollout = {collector.rollout_size}"
        )
    if isinstance(algo, PPOConfig):
        check_ppo_config(algo, collector.rollout_size)
    params = model_params(cfg.env)  # validates env.params
    check_model_config(model, control_high(params))
    check_eval_config(cfg.eval)
    _int("eval.dev_paths", evaluation.dev_paths, 2)
    _int("eval.dev_interval", evaluation.dev_interval, 1)
    seed = _int("seed", cfg.seed, 0)
    for name in ("dev_seed", "seed"):
        if getattr(evaluation, name) == seed:
            raise ValueError(
                f"eval.{name}={seed} equals the training seed; allowed: any other integer "
                "(training, development and final paths must not share noise)"
            )
    if evaluation.dev_seed == evaluation.seed:
        raise ValueError(
            f"eval.dev_seed={evaluation.dev_seed} equals eval.seed; allowed: any other integer "
            "(the final evaluation must use fresh paths)"
        )
    check_logger_config(logger)
    unknown = [b for b in report.benchmarks if b not in BENCHMARKS]
    if unknown:
        raise ValueError(
            f"report.benchmarks={list(report.benchmarks)} is invalid; "
            f"allowed: subsets of {sorted(BENCHMARKS)}"
        )
    if report.path_start not in STARTS:
        raise ValueError(
            f"report.path_start={report.path_start!r} is unknown; allowed: {list(STARTS)}"
        )
    _int("report.path_candidates", report.path_candidates, 1)
    for other in report.compare:
        check_comparable(Path(other), evaluation.paths)
    stop = cfg.get("stop_after_rollouts")
    if stop is not None:
        _int("stop_after_rollouts", stop, 1)
    every = _int("checkpoint_every_rollouts", cfg.get("checkpoint_every_rollouts", 1), 1)
    check_range("threads", cfg.get("threads") or 1, 1)
    return TrainSettings(
        algo=algo,
        model=model,
        collector=collector,
        eval=evaluation,
        logger=logger,
        report=report,
        seed=seed,
        stop_after_rollouts=stop,
        checkpoint_every_rollouts=every,
        progress=bool(cfg.get("progress", True)),
    )
