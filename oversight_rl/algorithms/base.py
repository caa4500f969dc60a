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

from dataclasses import dataclass
from typing import Any, Protocol

from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from oversight_rl.checks import check_range
from oversight_rl.models.actor_critic import DeterministicPolicy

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
    :func:`~oversight_rl.schedule.cosine_factor` at ``n`` transitions: 1 up to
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

    on_policy = True  # a class attribute of each learner's config, not a setting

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


class Learner(Protocol):
    """A learner of the shared training loop.

    Attributes:
        config: its :class:`AlgoConfig` (``config.on_policy`` tells the two kinds apart).
        filters: whether the learner sees the Hawkes filter bank (False: the 40 filter inputs
            stay zero, in training and in evaluation).
        collection_policy: the exploring policy of data collection; writes ``"action"`` (the
            physical controls) and whatever ``update`` needs (e.g. latent and log-probability).
        rollout_keys: the root keys of a transition the learner needs (``("next", ...)`` entries
            included); the collector keeps only these.
    """

    config: AlgoConfig
    filters: bool
    collection_policy: TensorDictModuleBase
    rollout_keys: tuple

    def before_collect(self, transitions: int, total: int) -> None:
        """Called before each collection round: ``transitions`` of the budget's ``total`` were
        collected before it."""

    def update(self, rollout: TensorDictBase, transitions: int) -> dict[str, float]:
        """Learn from one round ``[envs, rollout_decisions]``; ``transitions`` is the number
        of transitions collected before it (the schedules' position). Returns scalar metrics
        (logged under ``train/``)."""

    def final_state(self) -> dict[str, float]:
        """Scalars of the learner's end state for the run report (e.g. SAC's temperature)."""

    def deploy_policy(self) -> DeterministicPolicy:
        """The deterministic policy that evaluation runs."""

    def state_dict(self) -> dict[str, Any]:
        """Everything a resumed run needs (networks, optimisers, targets, replay)."""

    def policy_state_dict(self) -> dict[str, Any]:
        """What :meth:`deploy_policy` needs, and nothing else (``best.pt``)."""

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore ``state_dict()`` or ``policy_state_dict()``."""
