"""Network Hawkes-PPO (docs/model.md section 7.6): PPO on the network env with one centralised
policy whose parameters every agent shares.

The actor and the critic are :mod:`oversight_rl.models.network`'s (each agent's observation, a
mean/max summary of the others and the free supervisors; a critic of the network state). The
policy is the product of the agents' squashed Gaussians, so the PPO ratio is that of the joint
action (the log-densities summed over agents); the reward is the network's, the sum of the
agents' rewards divided by ``reward_scale``. Everything else (GAE, clipping, entropy bonus,
optimisers, schedules, checkpoints) is :class:`~oversight_rl.algorithms.ppo.PPO`'s.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import TensorDictBase

from oversight_rl.algorithms.ppo import PPO
from oversight_rl.envs.network import GROUP
from oversight_rl.models.actor_critic import DeterministicPolicy, ModelConfig
from oversight_rl.models.network import NETWORK_KEYS, make_network_actor, make_network_critic


class NetworkPolicy(DeterministicPolicy):
    """A trained network policy for the network evaluator: every agent's Gaussian mean,
    squashed, at ``("agents", "action")``. It acts on any number of agents and supervisors
    (its networks pool over the agents)."""

    envs = ("network",)
    filters_key = (GROUP, "filters")


class NetworkPPO(PPO):
    """Centralised PPO with parameters shared across the agents.

    Examples:
        >>> from oversight_rl.algorithms.ppo import PPOConfig
        >>> learner = NetworkPPO(PPOConfig(), ModelConfig(), 46, (1.0, 1.0, 4.0))
        >>> learner.deploy_policy().envs
        ('network',)
    """

    envs = ("network",)
    loss_keys = (*NETWORK_KEYS, "latent", "latent_log_prob", "advantage", "value_target")
    rollout_keys = (
        *NETWORK_KEYS,
        "latent",
        "latent_log_prob",
        (GROUP, "action"),
        ("next", GROUP, "observation"),
        ("next", GROUP, "regime"),
        ("next", "free_supervisors"),
        ("next", GROUP, "reward"),
        ("next", "done"),
        ("next", "terminated"),
    )

    @staticmethod
    def networks(model: ModelConfig, observation_dim: int, control_high: Sequence[float]):
        """``(actor, collection policy, critic)`` of :mod:`oversight_rl.models.network`."""
        return (*make_network_actor(model, observation_dim, control_high),
                make_network_critic(model, observation_dim))

    def estimate(self, rollout: TensorDictBase) -> TensorDictBase:
        """The network reward ``("next", "reward")`` (the agents' sum), then PPO's GAE."""
        reward = rollout.get(("next", GROUP, "reward")).sum(-2)
        rollout.set(("next", "reward"), reward)
        return super().estimate(rollout)

    def critic_value(self, batch: TensorDictBase) -> torch.Tensor:
        """``V`` of the network state."""
        return self.critic(batch.select(*NETWORK_KEYS).copy()).get("state_value")

    def deploy_policy(self) -> NetworkPolicy:
        return NetworkPolicy(self.collection_policy, self.filters, self.config.label)
