"""The shared loop's selection and logging cadence, with a stub learner of the declared contract.

Pins: the initial policy is a development candidate, so a learner that only harms its start is
reported at its start (``best.pt`` at 0 transitions); training metrics are averaged over whole
episodes of every path, so a metric that follows the within-episode cycle logs the same value at
every point; ``build`` sets that cadence from ``log_episodes``.
"""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_module

from oversight_rl.algorithms import Learner
from oversight_rl.algorithms.base import AlgoConfig
from oversight_rl.app.store import register_configs
from oversight_rl.envs.factory import EnvConfig, EnvSpec, make_env
from oversight_rl.evaluation.baselines import ConstantPolicy
from oversight_rl.evaluation.evaluator import Evaluator
from oversight_rl.models.actor_critic import ModelConfig
from oversight_rl.physics.params import ModelParams
from oversight_rl.training.build import build
from oversight_rl.training.checkpoint import load_checkpoint
from oversight_rl.training.collector import RolloutCollector
from oversight_rl.training.config import (
    CollectorConfig,
    ReportConfig,
    TrainEvalConfig,
    TrainSettings,
    check_train_config,
)
from oversight_rl.training.loggers import LoggerConfig, MetricLogger
from oversight_rl.training.loop import Trainer

ENVS, DECISIONS = 8, 16  # horizon 0.8: 16 decisions per episode
SPEC = EnvSpec(ModelParams(horizon=0.8))
START = (0.35, 0.45, 0.1)
IDLE = (0.0, 0.0, 4.0)  # an idle Human who asks to switch all the time


class DegradingLearner(Learner):
    """Each update moves the deployed constant controls from ``START`` towards ``IDLE``, and
    reports the mean time ``t`` of the round's decisions (a metric with the episode cycle)."""

    on_policy = True
    rollout_keys = ("observation", "regime", "action", ("next", "reward"), ("next", "done"))

    def __init__(self, steps_to_idle: int) -> None:
        self.config, self.filters = AlgoConfig(rollout_decisions=1), False
        self.collection_policy = ConstantPolicy(*START)
        self.rounds, self.steps_to_idle = 0, steps_to_idle

    def before_collect(self, transitions, total):
        pass

    def update(self, rollout, transitions):
        self.rounds += 1
        return {"time": float(rollout.get("observation")[..., 0].mean())}

    def critic_value(self, batch):
        return torch.zeros(*batch.shape, 1)

    def final_state(self):
        return {}

    def deploy_policy(self):
        f = min(self.rounds / self.steps_to_idle, 1.0)
        return ConstantPolicy(*((1 - f) * s + f * i for s, i in zip(START, IDLE)))

    def state_dict(self):
        return {"rounds": self.rounds}

    def policy_state_dict(self):
        return {"rounds": self.rounds}

    def load_state_dict(self, state):
        self.rounds = state["rounds"]


def _trainer(tmp_path: Path, learner: Learner, total: int, dev_interval: int) -> Trainer:
    env = make_env(SPEC, ENVS, "split", filters=False, seed=3)
    collector = RolloutCollector(env, learner.collection_policy, 1, learner.rollout_keys)
    dev = Evaluator(SPEC, paths=16, seed=1, filters=False, progress=False)
    logger = MetricLogger(tmp_path, LoggerConfig(), "stub")
    settings = TrainSettings(
        env=EnvConfig(params=SPEC.params), algo=learner.config, model=ModelConfig(),
        collector=CollectorConfig(envs=ENVS, total_transitions=total),
        eval=TrainEvalConfig(dev_paths=16, dev_interval=dev_interval), logger=LoggerConfig(),
        report=ReportConfig(benchmarks=[]), seed=3, stop_after_transitions=None,
        checkpoint_interval=10**9, log_episodes=1, threads=None, kernel_threads=None,
        progress=False)
    return Trainer(learner, collector, dev, logger, tmp_path, settings)


def test_the_start_is_selected_when_training_only_harms_it(tmp_path):
    """Development evaluations at 0, 64, 128 and 192 transitions of a learner that drifts
    towards an idle Human: the start is the best candidate, and ``best.pt`` holds it."""
    result = _trainer(tmp_path, DegradingLearner(steps_to_idle=16), 192, 64).run()
    values = [h["value"] for h in result.state.dev_history]
    assert [h["transitions"] for h in result.state.dev_history] == [0, 64, 128, 192]
    assert values[0] > max(values[1:]) + 0.5, values  # the drift clearly harms the start
    assert result.state.best_transitions == 0 and result.state.best_value == values[0]
    best = load_checkpoint(result.best_checkpoint)
    assert best["selected"] == {"transitions": 0, "dev_value": values[0]}
    assert best["learner"] == {"rounds": 0}


def test_training_metrics_are_averaged_over_whole_episodes(tmp_path):
    """Three episodes of 16 decisions, logged every episode of every path: the mean decision
    time of each logged point is the episode's mean ``(0 + ... + 15) * 0.05 / 16`` (a log
    over part of an episode would follow the within-episode cycle instead)."""
    _trainer(tmp_path, DegradingLearner(steps_to_idle=10**6), 3 * ENVS * DECISIONS, 10**9).run()
    with open(tmp_path / "metrics" / "train.csv") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["step"]) for r in rows] == [ENVS * DECISIONS * k for k in (1, 2, 3)]
    for row in rows:
        assert float(row["time"]) == pytest.approx(7.5 * 0.05, abs=1e-6)


def test_build_logs_every_log_episodes_whole_episodes(tmp_path):
    """``log_episodes = 2`` at 16 paths and 16 decisions per episode: 512 transitions."""
    register_configs()
    with initialize_config_module(config_module="oversight_rl.conf", version_base="1.3"):
        cfg = compose(config_name="train", overrides=[
            "experiment=smoke", "collector.envs=16", "env.params.horizon=0.8",
            "log_episodes=2", "progress=false", "threads=1",
        ])
    trainer, _ = build(cfg, check_train_config(cfg), tmp_path, None)
    assert trainer.log_interval == 2 * 16 * 16
