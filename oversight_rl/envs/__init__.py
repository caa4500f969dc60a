"""Environments: the batched TorchRL simulator (and its Gymnasium registration)."""

from oversight_rl.envs.turbulent_oversight import TurbulentOversightEnv

__all__ = ["TurbulentOversightEnv"]
