"""What the shared training loop needs from a learner, and config helpers.

The loop (:mod:`oversight_rl.training.loop`) collects rollouts with the learner's
``collection_policy``, hands each rollout to ``update`` and evaluates ``deploy_policy()``; a
learner keeps everything else (networks, losses, optimisers, replay buffers) to itself. PPO
(:mod:`oversight_rl.algorithms.ppo`) is the first learner; SAC, DDPG and CT-DDPG implement the
same protocol.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, Protocol, TypeVar

from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from oversight_rl.models.policy import DeterministicPolicy

T = TypeVar("T")


class Learner(Protocol):
    """A learner of the shared training loop.

    Attributes:
        filters: whether the learner sees the Hawkes filter bank (False: the 40 filter inputs
            stay zero, in training and in evaluation).
        collection_policy: the exploring policy of data collection; writes ``"action"`` (the
            physical controls) and whatever ``update`` needs (e.g. latent and log-probability).
        rollout_keys: the root keys of a transition the learner needs (``("next", ...)`` entries
            included); the collector keeps only these.
    """

    filters: bool
    collection_policy: TensorDictModuleBase
    rollout_keys: tuple

    def update(self, rollout: TensorDictBase, transitions: int) -> dict[str, float]:
        """Learn from one rollout ``[envs, decisions]``; ``transitions`` is the number of
        transitions collected before it (the learning-rate schedule's position). Returns
        scalar metrics (logged under ``train/``)."""

    def deploy_policy(self) -> DeterministicPolicy:
        """The deterministic policy that evaluation runs."""

    def state_dict(self) -> dict[str, Any]:
        """Networks and optimiser states (plain tensors and containers)."""

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore ``state_dict()``."""


def dataclass_from(cls: type[T], cfg: Mapping | DictConfig | T | None, prefix: str) -> T:
    """A ``cls`` instance from a mapping (a Hydra node or a plain dict), validating the keys.

    Raises:
        ValueError: naming ``prefix.<field>`` for keys that ``cls`` does not have.

    Examples:
        >>> from oversight_rl.models.policy import ModelConfig
        >>> dataclass_from(ModelConfig, {"hidden": [64]}, "model").hidden
        [64]
    """
    if cfg is None:
        return cls()
    if isinstance(cfg, cls):
        return cfg
    if isinstance(cfg, DictConfig):
        cfg = OmegaConf.to_container(cfg, resolve=True)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(cfg) - names)
    if unknown:
        raise ValueError(
            f"{prefix} has unknown fields {[f'{prefix}.{k}' for k in unknown]}; "
            f"allowed: {sorted(names)}"
        )
    return cls(**dict(cfg))


def check_range(name: str, value, low=None, high=None, low_open=False, high_open=False) -> None:
    """Raise ``ValueError("name=value is out of range; allowed: [low, high)")`` if needed.

    Examples:
        >>> check_range("algo.actor_lr", -1.0, 0.0, low_open=True)
        Traceback (most recent call last):
        ...
        ValueError: algo.actor_lr=-1.0 is out of range; allowed: (0.0, inf)
    """
    ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    if ok and low is not None:
        ok = value > low if low_open else value >= low
    if ok and high is not None:
        ok = value < high if high_open else value <= high
    if not ok:
        left = "(" if low_open or low is None else "["
        right = ")" if high_open or high is None else "]"
        lo = "-inf" if low is None else low
        hi = "inf" if high is None else high
        raise ValueError(f"{name}={value!r} is out of range; allowed: {left}{lo}, {hi}{right}")
