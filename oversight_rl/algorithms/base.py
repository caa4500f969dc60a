"""What the shared training loop needs from a learner, and the settings every learner shares.

The loop (:mod:`oversight_rl.training.loop`) is BenchMARL's design on one environment: before
each collection round it calls ``learner.before_collect(transitions, total)`` (the per-step hook:
warm-up actions, exploration-noise decay), collects ``config.rollout_decisions`` decisions of
every environment with ``learner.collection_policy``, hands them to ``update`` and evaluates
``deploy_policy()``. An on-policy learner (PPO) learns from each rollout and forgets it; an
off-policy learner (SAC, DDPG: :mod:`oversight_rl.algorithms.off_policy`) collects one vector
step per round, stores it in its replay buffer and takes its minibatch updates. A learner keeps
everything else (networks, losses, optimisers, replay buffers) to itself.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from oversight_rl.common.checks import check_range
from oversight_rl.models.actor_critic import DeterministicPolicy, ModelConfig

TRAIN_REWARD = "train_reward"  # ("next", TRAIN_REWARD) = reward / reward_scale, what losses read


def scale_rewards(rollout: TensorDictBase, reward_scale: float) -> TensorDictBase:
    """Write ``("next", "train_reward") = ("next", "reward") / reward_scale`` (in place)."""
    return rollout.set(("next", TRAIN_REWARD), rollout.get(("next", "reward")) / reward_scale)


@dataclass
class AlgoConfig:
    """The settings every learner's config extends (the Hydra ``algo`` group).

    ``name`` is the algo choice (``hawkes_ppo``, ``sac``, ...), ``label`` the method's name in
    tables and figures, ``learner`` the key of :data:`oversight_rl.algorithms.LEARNERS`,
    ``filters`` whether the learner sees the Hawkes filter bank, ``reward_scale`` the divisor of
    the training rewards (50), ``rollout_decisions`` the decisions of every environment collected
    per update round (PPO's rollout length; 1 for the off-policy learners) and
    ``minibatch_size`` the transitions per gradient step. Every learner has an actor and a
    critic learning rate, both multiplied by the factor ``c(n)`` of
    :func:`~oversight_rl.common.schedule.cosine_factor` at ``n`` transitions: 1 up to
    ``lr_decay_start``, a cosine down to ``lr_final_factor`` at ``lr_decay_end``, then constant.
    """

    name: str = "hawkes_ppo"
    label: str = "Hawkes-PPO"
    learner: str = "ppo"
    filters: bool = True
    reward_scale: float = 50.0
    rollout_decisions: int = 32
    minibatch_size: int = 4096
    actor_lr: float = 3e-4
    critic_lr: float = 5e-4
    lr_decay_start: int = 3_932_160
    lr_decay_end: int = 11_796_480
    lr_final_factor: float = 0.1

    def __post_init__(self) -> None:
        check_range("algo.reward_scale", self.reward_scale, 0.0, low_open=True)
        check_range("algo.rollout_decisions", self.rollout_decisions, 1, integer=True)
        check_range("algo.minibatch_size", self.minibatch_size, 1, integer=True)
        for name in ("actor_lr", "critic_lr"):
            check_range(f"algo.{name}", getattr(self, name), 0.0, low_open=True)
        check_range("algo.lr_decay_start", self.lr_decay_start, 0, integer=True)
        check_range("algo.lr_decay_end", self.lr_decay_end, self.lr_decay_start, low_open=True,
                    integer=True)
        check_range("algo.lr_final_factor", self.lr_final_factor, 0.0, 1.0, low_open=True)


class Learner(ABC):
    """The contract between a learner and the shared training loop: every hook the loop, the
    config checks and :func:`~oversight_rl.algorithms.make_learner` call.

    Class attributes:
        on_policy: True if the learner learns from each rollout and forgets it (PPO), False if
            it keeps a replay (SAC, DDPG, CT-DDPG).
        uses_params: True if the constructor takes the model parameters as ``params`` (CT-DDPG's
            value network knows the terminal payoff and the horizon).
        rollout_keys: the root keys of a transition the learner needs (``("next", ...)`` entries
            included); the collector keeps only these.
        uses_agents: True if the constructor takes the network's number of agents as
            ``agents`` (its networks are built for that many).
        envs: the env it learns on: ``("single",)`` (one agent) or ``("network",)`` (the
            network env, whose per-agent entries live under ``"agents"``).

    Attributes:
        config: its :class:`AlgoConfig`.
        filters: whether the learner sees the Hawkes filter bank (False: the 40 filter inputs
            stay zero, in training and in evaluation).
        collection_policy: the exploring policy of data collection; writes ``"action"`` (the
            physical controls) and whatever ``update`` needs (e.g. latent and log-probability).
    """

    on_policy: ClassVar[bool]
    uses_params: ClassVar[bool] = False
    uses_agents: ClassVar[bool] = False
    rollout_keys: ClassVar[tuple]
    envs: ClassVar[tuple[str, ...]] = ("single",)
    config: AlgoConfig
    filters: bool
    collection_policy: TensorDictModuleBase

    @classmethod
    def check_settings(
        cls, config: AlgoConfig, model: ModelConfig, control_high: Sequence[float], envs: int,
        total_transitions: int,
    ) -> None:
        """Checks across config groups at start-up, before anything is built (``envs``
        parallel paths, a budget of ``total_transitions``); raises ``ValueError`` naming the
        field and its allowed range. Nothing by default."""

    @abstractmethod
    def before_collect(self, transitions: int, total: int) -> None:
        """Called before each collection round: ``transitions`` of the budget's ``total`` were
        collected before it."""

    @abstractmethod
    def update(self, rollout: TensorDictBase, transitions: int) -> dict[str, float]:
        """Learn from one round ``[envs, rollout_decisions]``; ``transitions`` is the number
        of transitions collected before it (the schedules' position). Returns scalar metrics
        (logged under ``train/``)."""

    @abstractmethod
    def critic_value(self, batch: TensorDictBase) -> torch.Tensor:
        """What the critic believes: its value of the batch's decisions (``Q(o, v)``, or
        ``V(o)`` for a state-value critic) in training-reward units, ``[*batch, 1]``."""

    @abstractmethod
    def final_state(self) -> dict[str, float]:
        """Scalars of the learner's end state for the run report (e.g. SAC's temperature)."""

    @abstractmethod
    def deploy_policy(self) -> DeterministicPolicy:
        """The deterministic policy that evaluation runs."""

    @abstractmethod
    def state_dict(self) -> dict[str, Any]:
        """Everything a resumed run needs (networks, optimisers, targets, replay)."""

    @abstractmethod
    def policy_state_dict(self) -> dict[str, Any]:
        """What :meth:`deploy_policy` needs, and nothing else (``best.pt``)."""

    @abstractmethod
    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore ``state_dict()`` or ``policy_state_dict()``."""
