"""MAPPO and IPPO (docs/model.md section 7.7): per-agent PPO on the network env with TorchRL's
:class:`~torchrl.modules.MultiAgentMLP`, as BenchMARL builds them.

Each agent's input is its 46-number observation, its regime (one-hot) and the path's free
supervisors (49 numbers; ``MultiAgentMLP`` does not route by regime, so the regime is an
input). The actor is a ``MultiAgentMLP`` with parameters shared across agents and local inputs
(an agent sees only its own row), writing each agent's Gaussian over its latent controls; each
agent has its own PPO ratio and advantage (``("agents", ...)`` keys, GAE over the decisions).

* **MAPPO** (``algo.critic = centralised``): the critic is a centralised ``MultiAgentMLP``
  (every agent's value from the inputs of all agents, concatenated in agent order) and every
  agent's reward is the network's, the sum of the agents' rewards;
* **IPPO** (``algo.critic = local``): the critic sees the agent's own input only and each
  agent's reward is its own.

Settings, schedules and optimisers are :class:`~oversight_rl.algorithms.ppo.PPO`'s.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.envs.utils import ExplorationType
from torchrl.modules import IndependentNormal, MultiAgentMLP, ProbabilisticActor, ValueOperator

from oversight_rl.algorithms.base import TRAIN_REWARD
from oversight_rl.algorithms.network_ppo import NetworkPolicy
from oversight_rl.algorithms.ppo import PPO, PPOConfig
from oversight_rl.envs.network import GROUP
from oversight_rl.models.actor_critic import (
    N_CONTROLS,
    LatentToControls,
    ModelConfig,
    _activation,
    initial_mean_bias,
)

CRITICS = ("centralised", "local")
STATE = ((GROUP, "observation"), (GROUP, "regime"), "free_supervisors")


@dataclass
class MARLPPOConfig(PPOConfig):
    """PPO's settings and the critic: ``centralised`` (MAPPO) or ``local`` (IPPO)."""

    name: str = "hawkes_mappo"
    label: str = "Hawkes-MAPPO"
    learner: str = "marl_ppo"
    critic: str = "centralised"

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.critic not in CRITICS:
            raise ValueError(f"algo.critic={self.critic!r} is unknown; allowed: {list(CRITICS)}")


class AgentInput(nn.Module):
    """``[*B, N, 46]``, ``[*B, N, 1]``, ``[*B, 1]`` -> ``[*B, N, 49]``."""

    def forward(self, observation, regime, free):
        n = observation.shape[-2]
        one_hot = nn.functional.one_hot(regime.squeeze(-1).long(), 2).to(observation.dtype)
        return torch.cat([observation, one_hot,
                          free.unsqueeze(-2).expand(*free.shape[:-1], n, 1)], dim=-1)


class OnAgentInputs(nn.Module):
    """``net`` on :class:`AgentInput`'s rows."""

    def __init__(self, net: nn.Module) -> None:
        super().__init__()
        self.inputs, self.net = AgentInput(), net

    def forward(self, observation, regime, free):
        return self.net(self.inputs(observation, regime, free))


class GaussianHead(nn.Module):
    """Means and clipped log-stds of a ``2 x 3`` output."""

    def __init__(self, log_std_min: float, log_std_max: float) -> None:
        super().__init__()
        self.log_std_min, self.log_std_max = float(log_std_min), float(log_std_max)

    def forward(self, out: torch.Tensor):
        loc, log_std = out.chunk(2, dim=-1)
        return loc, log_std.clamp(self.log_std_min, self.log_std_max).exp()


def multi_agent_mlp(cfg: ModelConfig, inputs: int, outputs: int, agents: int,
                    centralised: bool, output_gain: float,
                    output_bias: torch.Tensor | float = 0.0) -> MultiAgentMLP:
    """A shared-parameter :class:`MultiAgentMLP` with the model's widths, orthogonal weights
    (hidden gain, then ``output_gain``) and zero hidden biases, as every learner's networks."""
    net = MultiAgentMLP(inputs, outputs, agents, centralized=centralised, share_params=True,
                        depth=len(cfg.hidden), num_cells=list(cfg.hidden),
                        activation_class=_activation(cfg))
    weights = sorted((k for k in net.params.keys(True, True) if k[-1] == "weight"),
                     key=lambda k: int(k[0]))
    with torch.no_grad():
        for i, key in enumerate(weights):
            last = i == len(weights) - 1
            nn.init.orthogonal_(net.params[key], gain=output_gain if last else cfg.hidden_gain)
            bias = net.params[(*key[:-1], "bias")]
            bias.copy_(torch.as_tensor(output_bias if last else 0.0).to(bias.dtype)
                       .expand_as(bias))
    return net


class MARLPPO(PPO):
    """MAPPO or IPPO (``algo.critic``) on ``agents`` agents.

    Examples:
        >>> learner = MARLPPO(MARLPPOConfig(critic="local"), ModelConfig(), 46, (1.0, 1.0, 4.0),
        ...                   agents=3)
        >>> learner.deploy_policy().envs
        ('network',)
    """

    envs = ("network",)
    uses_agents = True
    loss_tensor_keys: ClassVar[dict] = {  # every agent its own ratio, value and advantage
        "action": (GROUP, "latent"), "sample_log_prob": (GROUP, "latent_log_prob"),
        "value": (GROUP, "state_value"), "reward": (GROUP, TRAIN_REWARD),
        "done": (GROUP, "done"), "terminated": (GROUP, "terminated"),
        "advantage": (GROUP, "advantage"), "value_target": (GROUP, "value_target"),
    }
    loss_keys = (*STATE, (GROUP, "latent"), (GROUP, "latent_log_prob"), (GROUP, "advantage"),
                 (GROUP, "value_target"))
    rollout_keys = (
        *STATE,
        (GROUP, "latent"),
        (GROUP, "latent_log_prob"),
        (GROUP, "action"),
        ("next", GROUP, "observation"),
        ("next", GROUP, "regime"),
        ("next", "free_supervisors"),
        ("next", GROUP, "reward"),
        ("next", "done"),
        ("next", "terminated"),
    )

    def __init__(self, config: MARLPPOConfig, model: ModelConfig, observation_dim: int,
                 control_high: Sequence[float], agents: int = 1) -> None:
        self.agents = int(agents)
        super().__init__(config, model, observation_dim, control_high)

    def networks(self, model: ModelConfig, observation_dim: int, control_high: Sequence[float]):
        """``(actor, collection policy, critic)`` on ``MultiAgentMLP``."""
        inputs = observation_dim + 3
        bias = torch.cat([initial_mean_bias(model, control_high),
                          torch.full((N_CONTROLS,), float(model.log_std_init),
                                     dtype=torch.float64)]).float()
        actor_net = multi_agent_mlp(model, inputs, 2 * N_CONTROLS, self.agents, False,
                                    model.actor_output_gain, bias)
        params = TensorDictModule(
            OnAgentInputs(nn.Sequential(actor_net, GaussianHead(model.log_std_min,
                                                                model.log_std_max))),
            in_keys=list(STATE), out_keys=[(GROUP, "loc"), (GROUP, "scale")],
        )
        actor = ProbabilisticActor(
            params, in_keys={"loc": (GROUP, "loc"), "scale": (GROUP, "scale")},
            out_keys=[(GROUP, "latent")], distribution_class=IndependentNormal,
            return_log_prob=True, default_interaction_type=ExplorationType.RANDOM,
        )
        controls = TensorDictModule(LatentToControls(control_high), in_keys=[(GROUP, "latent")],
                                    out_keys=[(GROUP, "action")])
        critic_net = multi_agent_mlp(model, inputs, 1, self.agents,
                                     self.config.critic == "centralised",
                                     model.value_output_gain)
        critic = ValueOperator(OnAgentInputs(critic_net), in_keys=list(STATE),
                               out_keys=[(GROUP, "state_value")])
        return actor, TensorDictSequential(actor, controls), critic

    def estimate(self, rollout: TensorDictBase) -> TensorDictBase:
        """Each agent's scaled reward (the network's under MAPPO, its own under IPPO) and the
        path's done flags beside every agent, then GAE per agent; the advantages standardised
        over the rollout."""
        c = self.config
        nxt = rollout.get("next")
        reward = nxt.get((GROUP, "reward"))
        if c.critic == "centralised":
            reward = reward.sum(-2, keepdim=True).expand_as(reward)
        nxt.set((GROUP, TRAIN_REWARD), reward / c.reward_scale)
        for flag in ("done", "terminated"):
            nxt.set((GROUP, flag), nxt.get(flag).unsqueeze(-2).expand(*reward.shape))
        with torch.no_grad():
            self.loss.value_estimator(rollout)
        advantage = rollout.get((GROUP, "advantage"))
        rollout.set("raw_advantage", advantage)
        rollout.set("value_target", rollout.get((GROUP, "value_target")))
        if c.standardize_advantage:
            rollout.set((GROUP, "advantage"),
                        (advantage - advantage.mean()) / advantage.std().clamp_min(1e-8))
        return rollout

    def critic_value(self, batch: TensorDictBase) -> torch.Tensor:
        """Each agent's value ``[*batch, N, 1]``."""
        return self.critic(batch.select(*STATE).copy()).get((GROUP, "state_value"))

    def deploy_policy(self) -> NetworkPolicy:
        return NetworkPolicy(self.collection_policy, self.filters, self.config.label)

