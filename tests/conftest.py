"""Shared fixtures: one nominal recommender per parameter set for the whole session."""

from __future__ import annotations

import os

import pytest
import torch

os.environ.setdefault("WANDB_MODE", "offline")

from oversight_rl.envs import TurbulentOversightEnv
from oversight_rl.physics.params import ModelParams
from oversight_rl.physics.recommender import NominalRecommender


@pytest.fixture(scope="session")
def recommender() -> NominalRecommender:
    """The baseline recommender (solved once, then loaded from the on-disk cache)."""
    return NominalRecommender(ModelParams())


@pytest.fixture
def make_env(recommender):
    """Build a ``TurbulentOversightEnv`` that shares the session's recommender.

    The recommender depends only on the AI's own problem (horizon, delta, sigma, f, g, the AI
    cost and eta); for other values of those the env solves or loads its own.
    """

    def factory(params: ModelParams | None = None, **kwargs) -> TurbulentOversightEnv:
        kwargs.setdefault("dtype", torch.float64)
        params = params or ModelParams()
        shared = recommender if recommender.solves(params) else None
        return TurbulentOversightEnv(params, recommender=shared, **kwargs)

    return factory
