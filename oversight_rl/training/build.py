"""Builds everything a training run needs from its validated settings: the environment, the
learner, the collector, the development evaluator, the logger and the trainer."""

from __future__ import annotations

from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf

from oversight_rl.algorithms import learner_class, make_learner
from oversight_rl.envs.factory import EnvSpec, make_env, make_network_env
from oversight_rl.envs.network import GROUP
from oversight_rl.evaluation.evaluator import Evaluator, NetworkEvaluator
from oversight_rl.training.collector import RolloutCollector
from oversight_rl.training.config import TrainSettings, control_high
from oversight_rl.training.loggers import MetricLogger
from oversight_rl.training.loop import Trainer


def build(
    cfg: DictConfig, settings: TrainSettings, run_dir: Path, resume_step: int | None
) -> tuple[Trainer, EnvSpec]:
    """The trainer of a run (and the env spec that the final report reuses)."""
    spec = EnvSpec.from_config(settings.env)
    params = spec.params
    torch.manual_seed(settings.seed)
    network = "network" in learner_class(settings.algo).envs  # else the single-agent env
    env = (make_network_env if network else make_env)(
        spec, settings.collector.envs, "split", filters=settings.algo.filters, seed=settings.seed
    )
    key = (GROUP, "observation") if network else "observation"
    observation_dim = int(env.observation_spec[key].shape[-1])
    learner = make_learner(settings.algo, settings.model, observation_dim, control_high(params),
                           params, agents=spec.network.agents)
    collector = RolloutCollector(
        env, learner.collection_policy, settings.algo.rollout_decisions, learner.rollout_keys
    )
    dev = (NetworkEvaluator if network else Evaluator)(
        spec,
        paths=settings.eval.dev_paths,
        seed=settings.eval.dev_seed,
        starts=list(settings.eval.starts),
        filters=learner.filters,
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
    trainer = Trainer(learner, collector, dev, logger, run_dir, settings, header)
    return trainer, spec
