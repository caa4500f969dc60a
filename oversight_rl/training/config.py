"""Hydra schemas of the training entry point, and the start-up validation of a training config.

Groups of ``conf/train.yaml`` (BenchMARL's layout): ``env`` and ``eval`` (shared with
``oversight_rl.evaluate``; ``eval=training`` adds the development evaluation), ``algo``
(``hawkes_ppo``, ``ppo``, ``hawkes_sac``, ``sac``, ``hawkes_ddpg``, ``ddpg``, ``hawkes_ct_ddpg``,
``ct_ddpg``), ``model`` (``mlp``), ``collector`` (``default``), ``logger`` (``csv``,
``wandb``, ``tensorboard``), ``report`` (``default``) and ``experiment`` (``paper``, ``smoke``:
``# @package _global_`` budget presets). The defaults live in the dataclasses below and in the
learners' config classes; the yaml files hold only choices.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from omegaconf import DictConfig

from oversight_rl.algorithms import LEARNERS
from oversight_rl.algorithms.base import AlgoConfig
from oversight_rl.common.checks import check_range, check_seed, structured
from oversight_rl.envs.factory import EnvConfig, torch_dtype
from oversight_rl.envs.resources import check_memory
from oversight_rl.evaluation.evaluator import EvalConfig
from oversight_rl.evaluation.summary import read_summary
from oversight_rl.models.actor_critic import ModelConfig, check_model_controls
from oversight_rl.physics.params import ModelParams
from oversight_rl.physics.regimes import STARTS
from oversight_rl.physics.threads import resolve_threads
from oversight_rl.training.loggers import LoggerConfig


@dataclass
class CollectorConfig:
    """Data collection: parallel environments (half Human, half AI starts) and the training
    budget in transitions (a whole number of update rounds of ``envs x algo.rollout_decisions``,
    checked with the algo settings)."""

    envs: int = 1024
    total_transitions: int = 15_728_640

    def __post_init__(self) -> None:
        check_range("collector.envs", self.envs, 2, integer=True)
        if self.envs % 2:
            raise ValueError(
                f"collector.envs={self.envs} is out of range; allowed: even integers >= 2 "
                "(exactly half Human starts and half AI starts)"
            )
        check_range("collector.total_transitions", self.total_transitions, 2, integer=True)
        if self.envs > self.total_transitions:  # the setting that is too large is envs
            raise ValueError(
                f"collector.envs={self.envs} is out of range; allowed: even integers in [2, "
                f"collector.total_transitions={self.total_transitions}]"
            )


@dataclass
class TrainEvalConfig(EvalConfig):
    """Final evaluation (the :class:`EvalConfig` fields) plus the development evaluation that
    selects the checkpoint: every ``dev_interval`` transitions, ``dev_paths`` paths per start
    with ``dev_seed``, deterministic policy."""

    dev_paths: int = 1024
    dev_seed: int = 1
    dev_interval: int = 786_432

    def __post_init__(self) -> None:
        super().__post_init__()
        check_range("eval.dev_paths", self.dev_paths, 2, integer=True)
        check_seed("eval.dev_seed", self.dev_seed)
        check_range("eval.dev_interval", self.dev_interval, 1, integer=True)
        if self.dev_seed == self.seed:
            raise ValueError(
                f"eval.dev_seed={self.dev_seed} equals eval.seed; allowed: any other integer "
                "(the final evaluation must use fresh paths)"
            )


BENCHMARKS = {"pure_ai": "Pure AI"}  # conf/policy/<name>.yaml: its label in the report


@dataclass
class ReportConfig:
    """What the run's report holds besides the learned policy's results.

    ``benchmarks``: benchmark policies evaluated on the final-evaluation paths (names of
    :data:`BENCHMARKS`, the ``policy`` options of ``evaluate``); ``compare``: other run
    folders whose ``summary.json`` joins the method comparison; ``path_start`` and
    ``path_candidates``: the illustrative path is the first of that many final-evaluation paths
    from that start on which the policy switches (path 0 if none).
    """

    figures: bool = True
    benchmarks: list[str] = field(default_factory=lambda: ["pure_ai"])
    compare: list[str] = field(default_factory=list)
    path_start: str = "ai_start"
    path_candidates: int = 64

    def __post_init__(self) -> None:
        unknown = [b for b in self.benchmarks if b not in BENCHMARKS]
        if unknown:
            raise ValueError(
                f"report.benchmarks={list(self.benchmarks)} is invalid; "
                f"allowed: subsets of {sorted(BENCHMARKS)}"
            )
        if self.path_start not in STARTS:
            raise ValueError(
                f"report.path_start={self.path_start!r} is unknown; allowed: {list(STARTS)}"
            )
        check_range("report.path_candidates", self.path_candidates, 1, integer=True)


def control_high(params: ModelParams) -> tuple[float, float, float]:
    """Upper bounds ``(a_max, e_max, nu_max)`` of the physical controls."""
    return (params.action_max, params.effort_max, params.switch_rate_max)


@dataclass
class TrainSettings:
    """A validated training config, as typed objects."""

    env: EnvConfig
    algo: AlgoConfig
    model: ModelConfig
    collector: CollectorConfig
    eval: TrainEvalConfig
    logger: LoggerConfig
    report: ReportConfig
    seed: int
    stop_after_transitions: int | None
    checkpoint_interval: int
    log_episodes: int
    threads: int | None
    kernel_threads: int | None
    progress: bool


def training_schemas() -> list[tuple[str, str, type]]:
    """``(group, name, schema)`` of the training groups, for the ConfigStore."""
    return [
        ("eval", "training", TrainEvalConfig),
        *((("algo", f"{name}_schema", schema) for name, (schema, _) in LEARNERS.items())),
        ("model", "mlp", ModelConfig),
        ("collector", "collector_schema", CollectorConfig),
        ("logger", "logger_schema", LoggerConfig),
        ("report", "default", ReportConfig),
    ]


def check_budget(algo: AlgoConfig, collector: CollectorConfig) -> None:
    """The budget is a whole number of update rounds (the learner's
    :meth:`~oversight_rl.algorithms.base.Learner.check_settings` checks its minibatches)."""
    size = collector.envs * algo.rollout_decisions
    total = collector.total_transitions
    if total < size or total % size:
        low = max(total // size, 1) * size
        raise ValueError(
            f"collector.total_transitions={total} is not a whole number of update rounds of "
            f"collector.envs x algo.rollout_decisions = {size}; allowed: multiples of {size} "
            f"(e.g. {low} or {low + size})"
        )


def check_comparable(folder: Path, paths: int) -> None:
    """A ``report.compare`` run must exist and be evaluated on the same number of common-noise
    paths per start as this run (else its numbers are not paired with ours)."""
    summary = read_summary(folder, "report.compare")
    theirs = {s["n_paths"] + s["invalid_paths"] for s in summary.values()}
    if theirs != {paths}:
        raise ValueError(
            f"report.compare: {folder} was evaluated on {sorted(theirs)} paths per start, this "
            f"run on eval.paths={paths}; compare runs evaluated on the same common-noise paths"
        )


def check_env_fits_learner(name: str, learner: type, env: EnvConfig) -> int:
    """A single-agent learner trains on one agent, a network learner on the public
    observation; returns the agents per training path."""
    network = "network" in learner.envs
    if not network and env.agents > 1:
        raise ValueError(
            f"env.agents={env.agents} is a network; algo={name} learns one agent; allowed: "
            "env.agents=1, or a network learner (algo=network_hawkes_ppo, hawkes_mappo, mappo, "
            "hawkes_ippo, ippo)"
        )
    if network and env.observation != "public":
        raise ValueError(
            f"env.observation={env.observation} is not available to algo={name}; allowed: "
            "public"
        )
    return env.agents


def _flag(name: str, value) -> bool:
    """A true/false setting of the top level (which has no schema to type it)."""
    if not isinstance(value, bool):
        raise TypeError(f"{name}={value!r} is invalid; allowed: true, false")
    return value


def check_train_config(cfg: DictConfig) -> TrainSettings:
    """Turn a composed training config into typed settings, at start-up.

    Hydra checks keys and types; each group's dataclass checks its ranges on construction;
    this adds the checks across groups. Every error is a ``ValueError`` naming the field, its
    value and its allowed range.
    """
    learner = cfg.algo.get("learner", "ppo")
    if learner not in LEARNERS:
        raise ValueError(f"algo.learner={learner!r} is unknown; allowed: {sorted(LEARNERS)}")
    schemas = {
        "env": EnvConfig,
        "algo": LEARNERS[learner][0],
        "model": ModelConfig,
        "collector": CollectorConfig,
        "eval": TrainEvalConfig,
        "logger": LoggerConfig,
        "report": ReportConfig,
    }  # a resumed run's saved config is a plain mapping: give it its schemas again
    groups = {name: structured(schema, cfg[name], name) for name, schema in schemas.items()}
    algo, collector, evaluation = groups["algo"], groups["collector"], groups["eval"]
    check_budget(algo, collector)
    LEARNERS[learner][1].check_settings(  # the learner's own checks across groups
        algo, groups["model"], control_high(groups["env"].params), collector.envs,
        collector.total_transitions,
    )
    params: ModelParams = groups["env"].params
    check_model_controls(groups["model"], control_high(params))
    agents = check_env_fits_learner(cfg.algo.get("name", learner), LEARNERS[learner][1],
                                    groups["env"])
    dtype = torch_dtype(groups["env"].dtype)
    check_memory(params, collector.envs * agents, "collector.envs", dtype)  # before allocating
    check_memory(params, evaluation.paths * len(evaluation.starts), "eval.paths", dtype)
    check_memory(params, evaluation.dev_paths * 2, "eval.dev_paths", dtype)
    seed = check_seed("seed", cfg.seed)  # every seed is one the noise tells apart: the
    for name in ("dev_seed", "seed"):  # comparisons below compare the paths actually drawn
        if getattr(evaluation, name) == seed:
            raise ValueError(
                f"eval.{name}={seed} equals the training seed; allowed: any other integer "
                "(training, development and final paths must not share noise)"
            )
    for other in groups["report"].compare:
        check_comparable(Path(other), evaluation.paths)
    stop = cfg.get("stop_after_transitions")
    if stop is not None:
        check_range("stop_after_transitions", stop, 1, integer=True)
    intervals = {}
    for name in ("checkpoint_interval", "log_episodes"):
        intervals[name] = cfg.get(name)
        check_range(name, intervals[name], 1, integer=True)
    threads = resolve_threads(cfg.get("threads"))
    kernel_threads = resolve_threads(cfg.get("kernel_threads"), "kernel_threads")
    return TrainSettings(
        **groups,
        seed=seed,
        stop_after_transitions=stop,
        **intervals,
        threads=threads,
        kernel_threads=kernel_threads,
        progress=_flag("progress", cfg.get("progress", True)),
    )
