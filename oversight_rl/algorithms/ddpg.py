"""DDPG and Hawkes-DDPG (docs/model.md section 7.3): TorchRL's DDPGLoss on regime-routed networks.

One deterministic actor ``v = tanh(mu(o))`` and one critic ``Q(o, v)`` per regime, with a
Polyak target actor and target critic. The critic target of a transition is

    r / 50 + gamma (1 - terminated) Qbar(o', mubar(o')),

with the target networks of the next observation's regime; the actor maximises
``Q(o, mu(o))``. Exploration adds clipped Gaussian noise in normalised coordinates,
``clip(mu(o) + std N(0, 1), -1, 1)``, with ``std`` decreasing linearly from
``noise_start`` (0.25) to ``noise_end`` (0.05) over the first ``noise_decay_fraction`` (80%) of
the budget, then constant. The replay, warm-up and targets are
:class:`~oversight_rl.algorithms.off_policy.OffPolicyLearner`'s.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from torchrl.objectives import DDPGLoss

from oversight_rl.algorithms.base import TRAIN_REWARD
from oversight_rl.algorithms.off_policy import OffPolicyConfig, OffPolicyLearner, scheduled_adam
from oversight_rl.common.checks import check_range
from oversight_rl.models.actor_critic import ModelConfig
from oversight_rl.models.off_policy import Q_VALUE, make_deterministic_actor, make_q_critic

LOSS_METRICS = ("loss_actor", "loss_value", "pred_value", "target_value")


def noise_std(transitions: int, total: int, start: float, end: float, fraction: float) -> float:
    """The exploration std: linear from ``start`` at 0 to ``end`` at ``fraction * total``
    transitions, then ``end``.

    Examples:
        >>> [round(noise_std(n, 100, 0.25, 0.05, 0.8), 6) for n in (0, 40, 80, 100)]
        [0.25, 0.15, 0.05, 0.05]
    """
    progress = min(transitions / (fraction * total), 1.0)
    return start + (end - start) * progress


@dataclass
class DDPGConfig(OffPolicyConfig):
    """DDPG's settings beside the :class:`OffPolicyConfig` ones."""

    name: str = "hawkes_ddpg"
    label: str = "Hawkes-DDPG"
    learner: str = "ddpg"
    noise_start: float = 0.25
    noise_end: float = 0.05
    noise_decay_fraction: float = 0.8

    def __post_init__(self) -> None:
        super().__post_init__()
        check_range("algo.noise_start", self.noise_start, 0.0)
        check_range("algo.noise_end", self.noise_end, 0.0)
        check_range("algo.noise_decay_fraction", self.noise_decay_fraction, 0.0, 1.0,
                    low_open=True)


class DDPG(OffPolicyLearner):
    """Deterministic policy gradient with routed actor and critic and their Polyak targets.

    Examples:
        >>> ddpg = DDPG(DDPGConfig(), ModelConfig(), 46, (1.0, 1.0, 4.0))
        >>> sorted(ddpg.optimisers)
        ['actor', 'critic']
    """

    def __init__(
        self,
        config: DDPGConfig,
        model: ModelConfig,
        observation_dim: int,
        control_high: Sequence[float],
    ) -> None:
        super().__init__(config, model, observation_dim, control_high)
        self.actor = make_deterministic_actor(model, observation_dim, control_high)
        self.loss = DDPGLoss(
            self.actor,
            make_q_critic(model, observation_dim),
            loss_function="l2",
            delay_actor=True,
            delay_value=True,
        )
        self.loss.set_keys(reward=TRAIN_REWARD)
        self._one_step_targets()
        self.optimisers = {
            "actor": scheduled_adam(self.loss.actor_network_params.values(True, True),
                                    config.actor_lr),
            "critic": scheduled_adam(self.loss.value_network_params.values(True, True),
                                     config.critic_lr),
        }
        self._finish()

    def exploration(self, transitions: int, total: int) -> tuple[str, float]:
        c = self.config
        return "noise", noise_std(transitions, total, c.noise_start, c.noise_end,
                                  c.noise_decay_fraction)

    def critic_value(self, batch: TensorDictBase) -> torch.Tensor:
        """``Q(o, v)``."""
        loss = self.loss
        with loss.value_network_params.to_module(loss.value_network):
            return loss.value_network(batch.select(*loss.value_network.in_keys)).get(Q_VALUE)

    def gradient_step(self, batch: TensorDictBase) -> dict[str, float]:
        out = self.loss(batch)
        self._step(out["loss_actor"] + out["loss_value"])
        return {k: float(out[k].detach().mean()) for k in LOSS_METRICS}
