"""Environments: the batched TorchRL simulator, its transforms, the env factory and the
Gymnasium registration (``oversight_rl/TurbulentOversight-v0``, registered on import)."""

from oversight_rl.envs.factory import EnvConfig, EnvSpec, make_env
from oversight_rl.envs.transforms import HawkesFilterBank, PolicyObservation
from oversight_rl.envs.turbulent_oversight import TurbulentOversightEnv

# isort: split
from oversight_rl.envs import gym  # noqa: F401 (importing it registers the Gymnasium ids)

__all__ = [
    "EnvConfig",
    "EnvSpec",
    "HawkesFilterBank",
    "PolicyObservation",
    "TurbulentOversightEnv",
    "make_env",
]
