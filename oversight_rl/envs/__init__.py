"""Environments: the batched TorchRL simulator (and its Gymnasium registration)."""

from oversight_rl.envs.turbulent_oversight import TurbulentOversightEnv

# isort: split
from oversight_rl.envs import gym  # noqa: F401 (importing it registers the Gymnasium ids)

__all__ = ["TurbulentOversightEnv"]
