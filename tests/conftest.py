"""Shared fixtures: one nominal recommender per parameter set for the whole session."""

from __future__ import annotations

import os

import pytest
import torch

os.environ.setdefault("WANDB_MODE", "offline")

from oversight_rl.envs import TurbulentOversightEnv
from oversight_rl.params import ModelParams
from oversight_rl.recommender import NominalRecommender


@pytest.fixture(scope="session")
def recommender() -> NominalRecommender:
    """The baseline recommender (solved once, then loaded from the on-disk cache)."""
    return NominalRecommender(ModelParams())


@pytest.fixture
def make_env(recommender):
    """Build a ``TurbulentOversightEnv`` that shares the session's recommender.

    The recommender depends only on the project-problem parameters (delta, sigma, f, g, the
    AI cost and eta), which the tests here leave at baseline unless they pass their own.
    """

    def factory(params: ModelParams | None = None, **kwargs) -> TurbulentOversightEnv:
        kwargs.setdefault("dtype", torch.float64)
        return TurbulentOversightEnv(params, recommender=recommender, **kwargs)

    return factory
