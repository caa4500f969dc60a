"""Hawkes-PPO and PPO (docs/model.md section 7.1 and 7.2): TorchRL's ClipPPOLoss on regime-routed
networks.

Per rollout ``[envs, decisions]``:

1. rewards are divided by ``reward_scale`` (50);
2. TorchRL's GAE (``gamma = 1``, ``lambda = 0.95``) computes advantages and value targets once,
   with the critic frozen: the bootstrap value of a transition is the routed critic evaluated on
   the *next* observation, hence with the next observation's regime; terminal transitions are
   not bootstrapped and traces stop at episode ends;
3. the advantages are standardised over the whole rollout (not per minibatch);
4. ``epochs`` passes of shuffled minibatches through :class:`~torchrl.objectives.ClipPPOLoss`
   (clip 0.2, entropy 0.003 on the closed-form latent Gaussian entropy, value loss
   ``0.5 (V - R)^2``), with separate Adam optimisers and gradient-norm caps for actor and critic,
   learning rates multiplied by ``c(n)``
   (:func:`~oversight_rl.common.schedule.cosine_factor`).

``filters=False`` is the unfiltered PPO: the same learner on an environment whose filter bank is
disabled (the 40 filter inputs stay zero).
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import torch
from tensordict import TensorDictBase
from torchrl.objectives import ClipPPOLoss, ValueEstimators

from oversight_rl.algorithms.base import TRAIN_REWARD, AlgoConfig, Learner, scale_rewards
from oversight_rl.common.checks import check_range
from oversight_rl.common.schedule import set_learning_rates
from oversight_rl.models.actor_critic import (
    DeterministicPolicy,
    ModelConfig,
    make_actor,
    make_critic,
)

LOSS_KEYS = ("observation", "regime", "latent", "latent_log_prob", "advantage", "value_target")
LOSS_METRICS = (
    "loss_objective",
    "loss_critic",
    "loss_entropy",
    "entropy",
    "clip_fraction",
    "kl_approx",
    "explained_variance",
    "ESS",
    "max_ratio",
    "mean_ratio",
)


@dataclass
class PPOConfig(AlgoConfig):
    """Hyper-parameters of PPO (docs/model.md section 7.1) beside the :class:`AlgoConfig` ones.

    ``rollout_decisions`` (32) is the rollout length.
    """

    clip_epsilon: float = 0.2
    entropy_coeff: float = 0.003
    critic_coeff: float = 0.5
    gamma: float = 1.0
    lmbda: float = 0.95
    standardize_advantage: bool = True
    epochs: int = 4
    actor_max_grad_norm: float = 1.0
    critic_max_grad_norm: float = 5.0

    def __post_init__(self) -> None:
        super().__post_init__()
        check_ppo_config(self)


def check_ppo_config(cfg: PPOConfig) -> None:
    """Validate a PPO config; ``ValueError`` names the field and its allowed range (the
    minibatch against the rollout size is checked with the collector's settings)."""
    check_range("algo.clip_epsilon", cfg.clip_epsilon, 0.0, 1.0, low_open=True, high_open=True)
    check_range("algo.entropy_coeff", cfg.entropy_coeff, 0.0)
    check_range("algo.critic_coeff", cfg.critic_coeff, 0.0, low_open=True)
    check_range("algo.gamma", cfg.gamma, 0.0, 1.0, low_open=True)
    check_range("algo.lmbda", cfg.lmbda, 0.0, 1.0)
    for name in ("actor_max_grad_norm", "critic_max_grad_norm"):
        check_range(f"algo.{name}", getattr(cfg, name), 0.0, low_open=True)
    check_range("algo.epochs", cfg.epochs, 1, integer=True)


class PPO(Learner):
    """Clipped PPO on regime-routed actors and critics.

    Args:
        config: the hyper-parameters.
        model: network sizes and initialisation.
        observation_dim: length of the observation vector (46).
        control_high: upper bounds ``(a_max, e_max, nu_max)`` of the physical controls.

    Examples:
        >>> ppo = PPO(PPOConfig(), ModelConfig(), 46, (1.0, 1.0, 4.0))
        >>> sorted(ppo.state_dict())
        ['actor', 'actor_optim', 'critic', 'critic_optim']
    """

    on_policy = True
    loss_keys = LOSS_KEYS  # what a minibatch holds
    # ClipPPOLoss's keys besides its defaults
    loss_tensor_keys: ClassVar[dict] = {"reward": TRAIN_REWARD}
    rollout_keys = (
        "observation",
        "regime",
        "latent",
        "latent_log_prob",
        "action",
        ("next", "observation"),
        ("next", "regime"),
        ("next", "reward"),
        ("next", "done"),
        ("next", "terminated"),
    )

    @classmethod
    def check_settings(cls, config, model, control_high, envs, total_transitions) -> None:
        """Every minibatch comes from one rollout."""
        size = envs * config.rollout_decisions
        if config.minibatch_size > size:
            raise ValueError(
                f"algo.minibatch_size={config.minibatch_size} is out of range; allowed: "
                f"[1, {size}] (the rollout size collector.envs x algo.rollout_decisions)"
            )

    def __init__(
        self,
        config: PPOConfig,
        model: ModelConfig,
        observation_dim: int,
        control_high: Sequence[float],
    ) -> None:
        self.config, self.filters = config, bool(config.filters)
        self.actor, self.collection_policy, self.critic = self.networks(
            model, observation_dim, control_high
        )
        self.loss = ClipPPOLoss(
            self.actor,
            self.critic,
            clip_epsilon=config.clip_epsilon,
            entropy_bonus=True,
            entropy_coeff=config.entropy_coeff,
            critic_coeff=config.critic_coeff,
            loss_critic_type="l2",  # (V - R)^2, times critic_coeff = 0.5
            normalize_advantage=False,  # standardised once over the whole rollout instead
            functional=False,
        )
        self.loss.set_keys(**self.loss_tensor_keys)
        # deactivate_vmap: the routed critic selects rows by regime, which vmap cannot batch
        self.loss.make_value_estimator(
            ValueEstimators.GAE,
            gamma=config.gamma,
            lmbda=config.lmbda,
            time_dim=1,  # a rollout is [envs, decisions] (and per agent [envs, decisions, N])
            deactivate_vmap=True,
        )
        self.actor_optim = torch.optim.Adam(self.actor.parameters(), lr=config.actor_lr)
        self.critic_optim = torch.optim.Adam(self.critic.parameters(), lr=config.critic_lr)

    @staticmethod
    def networks(model: ModelConfig, observation_dim: int, control_high: Sequence[float]):
        """``(actor, collection policy, critic)``: the routed single-agent ones."""
        return (*make_actor(model, observation_dim, control_high),
                make_critic(model, observation_dim))

    # ------------------------------------------------------------------ per rollout
    def estimate(self, rollout: TensorDictBase) -> TensorDictBase:
        """Scaled rewards, GAE advantages and value targets of a rollout ``[envs, decisions]``.

        Writes ``("next", "train_reward")``, ``"state_value"``, ``("next", "state_value")``,
        ``"value_target"``, ``"advantage"`` (standardised over the rollout if configured) and
        ``"raw_advantage"``; the critic is not differentiated.
        """
        if rollout.batch_dims != 2:
            raise ValueError(
                f"a rollout is [envs, decisions], got batch size {tuple(rollout.batch_size)}"
            )
        scale_rewards(rollout, self.config.reward_scale)
        with torch.no_grad():
            self.loss.value_estimator(rollout)
        advantage = rollout.get("advantage")
        rollout.set("raw_advantage", advantage)
        if self.config.standardize_advantage:
            rollout.set(
                "advantage", (advantage - advantage.mean()) / advantage.std().clamp_min(1e-8)
            )
        return rollout

    def set_learning_rates(self, transitions: int) -> float:
        """Set both optimisers' learning rates for position ``transitions``; returns ``c(n)``."""
        return set_learning_rates(
            self.config, transitions,
            ((self.actor_optim, self.config.actor_lr), (self.critic_optim, self.config.critic_lr)),
        )

    def update(self, rollout: TensorDictBase, transitions: int) -> dict[str, float]:
        """GAE, then ``epochs`` passes of shuffled minibatches (see the module docstring).

        Args:
            rollout: ``[envs, decisions]`` with :attr:`rollout_keys`.
            transitions: transitions collected before this rollout (the schedule position).

        Returns:
            Metrics averaged over the minibatch steps: the loss terms and diagnostics of
            ClipPPOLoss, the gradient norms before clipping, the learning-rate factor and the
            raw advantage and value-target statistics.
        """
        c = self.config
        factor = self.set_learning_rates(transitions)
        rollout = self.estimate(rollout)
        flat = rollout.select(*self.loss_keys).reshape(-1)
        n = flat.shape[0]
        sums: dict[str, float] = defaultdict(float)
        steps = 0
        for _ in range(c.epochs):
            order = torch.randperm(n)
            for first in range(0, n, c.minibatch_size):
                out = self.loss(flat[order[first : first + c.minibatch_size]])
                actor_loss = out["loss_objective"] + out["loss_entropy"]
                self.actor_optim.zero_grad(set_to_none=True)
                self.critic_optim.zero_grad(set_to_none=True)
                (actor_loss + out["loss_critic"]).backward()
                sums["actor_grad_norm"] += float(
                    torch.nn.utils.clip_grad_norm_(self.actor.parameters(), c.actor_max_grad_norm)
                )
                sums["critic_grad_norm"] += float(
                    torch.nn.utils.clip_grad_norm_(self.critic.parameters(), c.critic_max_grad_norm)
                )
                self.actor_optim.step()
                self.critic_optim.step()
                for key in LOSS_METRICS:
                    sums[key] += float(out[key].detach().mean())  # per agent: their mean
                steps += 1
        metrics = {k: v / steps for k, v in sums.items()}
        raw, target = rollout.get("raw_advantage"), rollout.get("value_target")
        metrics.update(
            lr_factor=factor,
            advantage_mean=float(raw.mean()),
            advantage_std=float(raw.std()),
            value_target_mean=float(target.mean()),
            updates=steps,
        )
        return metrics

    def critic_value(self, batch: TensorDictBase) -> torch.Tensor:
        """``V(o)``."""
        return self.critic(batch.select("observation", "regime").copy()).get("state_value")

    # ------------------------------------------------------------------ deployment, checkpoints
    def deploy_policy(self) -> DeterministicPolicy:
        """The Gaussian-mean policy (shares the networks with this learner)."""
        return DeterministicPolicy(self.collection_policy, self.filters, self.config.label)

    def state_dict(self) -> dict:
        return {
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "actor_optim": self.actor_optim.state_dict(),
            "critic_optim": self.critic_optim.state_dict(),
        }

    def policy_state_dict(self) -> dict:
        return {"actor": self.actor.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.actor.load_state_dict(state["actor"])
        if "critic" in state:  # a full state, not a policy-only one
            self.critic.load_state_dict(state["critic"])
            self.actor_optim.load_state_dict(state["actor_optim"])
            self.critic_optim.load_state_dict(state["critic_optim"])

    def final_state(self) -> dict[str, float]:
        return {}

    def before_collect(self, transitions: int, total: int) -> None:
        """Nothing to do between PPO's rollouts."""
