"""What the shared training loop needs from a learner.

The loop (:mod:`oversight_rl.training.loop`) collects rollouts with the learner's
``collection_policy``, hands each rollout to ``update`` and evaluates ``deploy_policy()``; a
learner keeps everything else (networks, losses, optimisers, replay buffers) to itself. PPO
(:mod:`oversight_rl.algorithms.ppo`) is the first learner; SAC, DDPG and CT-DDPG implement the
same protocol.
"""

from __future__ import annotations

from typing import Any, Protocol

from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from oversight_rl.models.actor_critic import DeterministicPolicy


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
