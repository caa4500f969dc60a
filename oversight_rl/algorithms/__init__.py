"""Learners of the shared training loop, by the ``algo.learner`` name of their config."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from oversight_rl.algorithms.base import AlgoConfig, Learner
from oversight_rl.algorithms.ddpg import DDPG, DDPGConfig
from oversight_rl.algorithms.ppo import PPO, PPOConfig
from oversight_rl.algorithms.sac import SAC, SACConfig
from oversight_rl.checks import structured
from oversight_rl.models.actor_critic import ModelConfig

# algo.learner -> (config schema, learner class); each schema extends AlgoConfig
LEARNERS = {"ppo": (PPOConfig, PPO), "sac": (SACConfig, SAC), "ddpg": (DDPGConfig, DDPG)}


def make_learner(
    algo: Mapping | object, model: Mapping | object, observation_dim: int, control_high: Sequence[float]
) -> Learner:
    """The learner that ``algo.learner`` names, built from plain or Hydra configs.

    Examples:
        >>> learner = make_learner({"learner": "ppo", "filters": False}, {}, 46, (1.0, 1.0, 4.0))
        >>> learner.filters
        False
    """
    name = algo.get("learner", "ppo") if isinstance(algo, Mapping) else algo.learner
    if name not in LEARNERS:
        raise ValueError(f"algo.learner={name!r} is unknown; allowed: {sorted(LEARNERS)}")
    schema, cls = LEARNERS[name]
    return cls(
        structured(schema, algo, "algo"),
        structured(ModelConfig, model, "model"),
        observation_dim,
        control_high,
    )


__all__ = [
    "DDPG",
    "LEARNERS",
    "PPO",
    "SAC",
    "AlgoConfig",
    "DDPGConfig",
    "Learner",
    "PPOConfig",
    "SACConfig",
    "make_learner",
]
