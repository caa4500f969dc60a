"""Networks for a network of agents (docs/model.md section 7.6): parameters shared across the
agents, so relabelling the agents permutes the actions and leaves the value unchanged.

* :class:`OthersSummary`: per agent, the mean and the element-wise max of the *other* agents'
  encodings (zeros for a single agent). Mean and max rather than attention: two reductions
  that are exact for every ``N`` (the mean says how loaded the network is, the max whether one
  neighbour is in trouble), cheap at ``N <= 8``, and nothing to tune.
* :class:`PooledGaussianParams`: the centralised actor. Each agent's own 46-number observation,
  the summary of the others and the number of free supervisors go through the actor network of
  the agent's own regime (as the single-agent learner routes by regime), which writes the
  agent's Gaussian ``(loc, scale)`` of the latent controls ``(a, e, nu)``.
* :class:`PooledValue`: the critic of the network state, ``V = head(mean_i h_i, max_i h_i,
  free supervisors)`` with ``h_i`` the regime-routed encoding of agent ``i``.

Inputs: ``("agents", "observation")`` ``[*B, N, 46]``, ``("agents", "regime")`` ``[*B, N, 1]``,
``"free_supervisors"`` ``[*B, 1]``.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.envs.utils import ExplorationType
from torchrl.modules import IndependentNormal, ProbabilisticActor, ValueOperator

from oversight_rl.envs.network import GROUP
from oversight_rl.models.actor_critic import (
    N_CONTROLS,
    LatentToControls,
    ModelConfig,
    _activation,
    initial_mean_bias,
    routed_mlps,
)
from oversight_rl.models.routed import RegimeRouted, orthogonal_mlp

NETWORK_KEYS = ((GROUP, "observation"), (GROUP, "regime"), "free_supervisors")
ENCODING = 64  # width of an agent's encoding


class OthersSummary(nn.Module):
    """``[*B, N, k] -> [*B, N, 2k]``: per agent the mean and the max over the other agents.

    Examples:
        >>> h = torch.tensor([[[1.0], [2.0], [4.0]]])
        >>> OthersSummary()(h)[0].tolist()
        [[3.0, 4.0], [2.5, 4.0], [1.5, 2.0]]
    """

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        n = h.shape[-2]
        if n == 1:
            return h.new_zeros(*h.shape[:-1], 2 * h.shape[-1])
        mean = (h.sum(-2, keepdim=True) - h) / (n - 1)
        self_mask = torch.eye(n, dtype=torch.bool, device=h.device)[..., None]  # [i, j, 1]
        others = h.unsqueeze(-3).expand(*h.shape[:-2], n, n, h.shape[-1])  # [..., i, j, k]
        largest = others.masked_fill(self_mask, float("-inf")).amax(-2)
        return torch.cat([mean, largest], dim=-1)


def _free(free: torch.Tensor, n: int) -> torch.Tensor:
    """The path's free supervisors ``[*B, 1]`` beside every agent, ``[*B, N, 1]``."""
    return free.unsqueeze(-2).expand(*free.shape[:-1], n, 1)


class PooledGaussianParams(nn.Module):
    """The centralised actor's ``(loc, scale)`` per agent (see the module docstring).

    Args:
        encoder: routed networks ``46 -> ENCODING`` (each agent through its regime's).
        head: routed networks ``46 + 2 ENCODING + 1 -> 6`` (means and log-stds).
        log_std_min, log_std_max: the clip of the log-std.
    """

    def __init__(self, encoder: RegimeRouted, head: RegimeRouted, log_std_min: float,
                 log_std_max: float) -> None:
        super().__init__()
        self.encoder, self.head, self.summary = encoder, head, OthersSummary()
        self.log_std_min, self.log_std_max = float(log_std_min), float(log_std_max)

    def forward(self, observation: torch.Tensor, regime: torch.Tensor, free: torch.Tensor):
        others = self.summary(self.encoder(observation, regime))
        x = torch.cat([observation, others, _free(free, observation.shape[-2])], dim=-1)
        loc, log_std = self.head(x, regime).chunk(2, dim=-1)
        return loc, log_std.clamp(self.log_std_min, self.log_std_max).exp()


class PooledValue(nn.Module):
    """``V`` of the network state: a head on the mean and max of the agents' encodings and the
    free supervisors."""

    def __init__(self, encoder: RegimeRouted, head: nn.Module) -> None:
        super().__init__()
        self.encoder, self.head = encoder, head

    def forward(self, observation: torch.Tensor, regime: torch.Tensor, free: torch.Tensor):
        h = self.encoder(observation, regime)
        return self.head(torch.cat([h.mean(-2), h.amax(-2), free], dim=-1))


def _encoder(cfg: ModelConfig, observation_dim: int) -> RegimeRouted:
    return RegimeRouted.build(2, lambda: orthogonal_mlp(
        observation_dim, ENCODING, cfg.hidden[:1], _activation(cfg), cfg.hidden_gain,
        cfg.hidden_gain))


def make_network_actor(cfg: ModelConfig, observation_dim: int, control_high: Sequence[float]):
    """The centralised squashed-Gaussian actor: ``(actor, policy)`` as
    :func:`~oversight_rl.models.actor_critic.make_actor`, with the joint latent ``"latent"``
    ``[*B, N, 3]`` and its log-density ``"latent_log_prob"`` ``[*B]`` (summed over agents and
    controls) at the root and the physical controls at ``("agents", "action")``.

    Examples:
        >>> from tensordict import TensorDict
        >>> _, policy = make_network_actor(ModelConfig(), 46, (1.0, 1.0, 4.0))
        >>> td = TensorDict({"agents": TensorDict(observation=torch.zeros(2, 3, 46),
        ...     regime=torch.ones(2, 3, 1, dtype=torch.long), batch_size=[2, 3]),
        ...     "free_supervisors": torch.ones(2, 1)}, batch_size=[2])
        >>> from torchrl.envs.utils import set_exploration_type
        >>> with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        ...     policy(td)["agents", "action"][0, 0].round(decimals=2)
        tensor([0.5000, 0.5000, 0.1000])
    """
    bias = torch.cat([
        initial_mean_bias(cfg, control_high),
        torch.full((N_CONTROLS,), float(cfg.log_std_init), dtype=torch.float64),
    ])
    head = routed_mlps(cfg, observation_dim + 2 * ENCODING + 1, 2 * N_CONTROLS,
                       cfg.actor_output_gain, bias.float())
    params = TensorDictModule(
        PooledGaussianParams(_encoder(cfg, observation_dim), head, cfg.log_std_min,
                             cfg.log_std_max),
        in_keys=list(NETWORK_KEYS), out_keys=["loc", "scale"],
    )
    actor = ProbabilisticActor(
        params, in_keys=["loc", "scale"], out_keys=["latent"],
        distribution_class=IndependentNormal, distribution_kwargs={"event_dim": 2},
        return_log_prob=True, default_interaction_type=ExplorationType.RANDOM,
    )
    controls = TensorDictModule(LatentToControls(control_high), in_keys=["latent"],
                                out_keys=[(GROUP, "action")])
    return actor, TensorDictSequential(actor, controls)


def make_network_critic(cfg: ModelConfig, observation_dim: int) -> ValueOperator:
    """The critic of the network state, writing ``"state_value"`` ``[*B, 1]``."""
    head = orthogonal_mlp(2 * ENCODING + 1, 1, cfg.hidden[1:] or cfg.hidden, _activation(cfg),
                          cfg.hidden_gain, cfg.value_output_gain)
    return ValueOperator(PooledValue(_encoder(cfg, observation_dim), head),
                         in_keys=list(NETWORK_KEYS), out_keys=["state_value"])
