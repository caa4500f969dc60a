"""Learners of the shared training loop, by the ``algo.learner`` name of their config."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from oversight_rl.algorithms.base import AlgoConfig, Learner
from oversight_rl.algorithms.ct_ddpg import CTDDPG, CTDDPGConfig
from oversight_rl.algorithms.ddpg import DDPG, DDPGConfig
from oversight_rl.algorithms.marl_ppo import MARLPPO, MARLPPOConfig
from oversight_rl.algorithms.network_ppo import NetworkPPO
from oversight_rl.algorithms.ppo import PPO, PPOConfig
from oversight_rl.algorithms.sac import SAC, SACConfig
from oversight_rl.common.checks import structured
from oversight_rl.models.actor_critic import ModelConfig
from oversight_rl.physics.params import ModelParams

# algo.learner -> (config schema, learner class); each schema extends AlgoConfig
LEARNERS = {
    "ppo": (PPOConfig, PPO),
    "sac": (SACConfig, SAC),
    "ddpg": (DDPGConfig, DDPG),
    "ct_ddpg": (CTDDPGConfig, CTDDPG),
    "network_ppo": (PPOConfig, NetworkPPO),
    "marl_ppo": (MARLPPOConfig, MARLPPO),
}


def _entry(algo: Mapping | object) -> tuple[type[AlgoConfig], type[Learner]]:
    name = algo.get("learner", "ppo") if isinstance(algo, Mapping) else algo.learner
    if name not in LEARNERS:
        raise ValueError(f"algo.learner={name!r} is unknown; allowed: {sorted(LEARNERS)}")
    return LEARNERS[name]


def learner_class(algo: Mapping | object) -> type[Learner]:
    """The learner class that ``algo.learner`` names (``ValueError`` for an unknown name)."""
    return _entry(algo)[1]


def make_learner(
    algo: Mapping | object,
    model: Mapping | object,
    observation_dim: int,
    control_high: Sequence[float],
    params: ModelParams | None = None,
    agents: int = 1,
) -> Learner:
    """The learner that ``algo.learner`` names, built from plain or Hydra configs.

    ``params`` (the model parameters, baseline if None) reaches the learners whose class sets
    ``uses_params`` (CT-DDPG's value network knows the terminal payoff and the horizon);
    ``agents`` (the network's ``N``) those that set ``uses_agents`` (MAPPO, IPPO).

    Examples:
        >>> learner = make_learner({"learner": "ppo", "filters": False}, {}, 46, (1.0, 1.0, 4.0))
        >>> learner.filters
        False
    """
    schema, cls = _entry(algo)
    extra = {"params": params} if cls.uses_params else {}
    if cls.uses_agents:
        extra["agents"] = agents
    return cls(
        structured(schema, algo, "algo"),
        structured(ModelConfig, model, "model"),
        observation_dim,
        control_high,
        **extra,
    )


__all__ = [
    "CTDDPG",
    "DDPG",
    "LEARNERS",
    "MARLPPO",
    "PPO",
    "SAC",
    "AlgoConfig",
    "CTDDPGConfig",
    "DDPGConfig",
    "Learner",
    "MARLPPOConfig",
    "NetworkPPO",
    "PPOConfig",
    "SACConfig",
    "learner_class",
    "make_learner",
]
