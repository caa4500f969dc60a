"""Environments: the batched TorchRL simulator, its transforms, the env factory and the
Gymnasium registration (``oversight_rl/TurbulentOversight-v0``, registered on import)."""

from oversight_rl.envs.factory import EnvConfig, EnvSpec, make_env, make_network_env
from oversight_rl.envs.network import NetworkOversightEnv
from oversight_rl.envs.transforms import HawkesFilterBank, PolicyObservation
from oversight_rl.envs.turbulent_oversight import TurbulentOversightEnv

# isort: split
from oversight_rl.envs import gym  # noqa: F401 (importing it registers the Gymnasium ids)

__all__ = [
    "EnvConfig",
    "EnvSpec",
    "HawkesFilterBank",
    "NetworkOversightEnv",
    "PolicyObservation",
    "TurbulentOversightEnv",
    "make_env",
    "make_network_env",
]
