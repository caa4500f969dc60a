"""Hydra schemas: the defaults of every config group live here, in dataclasses.

The yaml files under ``conf/`` hold only changes to these defaults. Every object can also be
built without Hydra (``TurbulentOversightEnv(params=ModelParams(...))``); Hydra only composes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf

from oversight_rl.params import ModelParams

DTYPES = {"float32": torch.float32, "float64": torch.float64}
STARTS = {"ai_start": 1, "human_start": 0}  # summary key -> initial regime


@dataclass
class EnvConfig:
    """The simulator: model parameters and numerical settings."""

    params: ModelParams = field(default_factory=ModelParams)
    dtype: str = "float32"
    device: str = "cpu"
    max_reported_incidents: int = 8


@dataclass
class EvalConfig:
    """Monte Carlo evaluation: paths per initial regime and the common-noise seed."""

    paths: int = 4096
    seed: int = 2024
    starts: list[str] = field(default_factory=lambda: list(STARTS))
    progress: bool = True


def register_configs() -> None:
    """Register the schemas as the ``baseline``/``default`` options of their groups."""
    cs = ConfigStore.instance()
    cs.store(group="env", name="baseline", node=EnvConfig)
    cs.store(group="eval", name="default", node=EvalConfig)


def model_params(cfg: DictConfig) -> ModelParams:
    """``ModelParams`` from a composed ``env`` config (validated on construction)."""
    return ModelParams(**OmegaConf.to_container(cfg.params, resolve=True))


def torch_dtype(name: str) -> torch.dtype:
    if name not in DTYPES:
        raise ValueError(f"env.dtype={name!r} is not supported; allowed: {sorted(DTYPES)}")
    return DTYPES[name]


def check_eval_config(cfg: DictConfig) -> None:
    """Validate an ``eval`` config with messages that name the field."""
    if cfg.paths < 2:
        raise ValueError(f"eval.paths={cfg.paths} is out of range; allowed: integers >= 2")
    unknown = [s for s in cfg.starts if s not in STARTS]
    if unknown or not cfg.starts:
        raise ValueError(f"eval.starts={list(cfg.starts)} is invalid; allowed: a non-empty subset of {list(STARTS)}")
