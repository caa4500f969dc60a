"""Networks of CT-DDPG (docs/model.md section 7.4): value, advantage rate and actor per regime.

* :class:`TerminalValue`: ``V(o) = g(x) / s + (T - t) v(o)`` with ``s`` the reward scale (50),
  so that ``V = g(x) / s`` at ``t = T`` for any weights; ``v`` is routed by regime and reads
  the observation's ``t`` (column 0) and ``X`` (column 1).
* :func:`make_rate_network`: ``q(o, v)`` on the observation and the normalised control (46 + 3
  inputs), writing ``"rate"``.
* the actor is DDPG's ``v = tanh(mu(o))``
  (:func:`~oversight_rl.models.off_policy.make_deterministic_actor`).

Initialisation (:func:`tie_regimes_and_zero_filters`): the two regime networks start as
identical copies (then train apart), and the first-layer weights on the 40 filter coordinates
start at zero (then are learned), for every CT-DDPG network.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from tensordict.nn import TensorDictModule
from torch import nn

from oversight_rl.envs.transforms import filter_columns
from oversight_rl.models.actor_critic import N_CONTROLS, OBSERVATION_KEYS, ModelConfig, routed_mlps
from oversight_rl.models.off_policy import CONTROL, RoutedQ
from oversight_rl.models.routed import RegimeRouted

RATE = "rate"
VALUE = "state_value"


def tie_regimes_and_zero_filters(routed: RegimeRouted, filters: int) -> RegimeRouted:
    """Zero the first-layer weights on the ``filters`` filter columns of network 0, then copy
    network 0 into every other regime's network (in place; returns ``routed``)."""
    first = next(m for m in routed.networks[0].modules() if isinstance(m, nn.Linear))
    with torch.no_grad():
        first.weight[:, filter_columns(filters)] = 0.0
        for net in routed.networks[1:]:
            net.load_state_dict(routed.networks[0].state_dict())
    return routed


class TerminalValue(nn.Module):
    """``V(o) = g(x) / scale + (horizon - t) v(o)``, ``v`` routed by regime.

    Args:
        routed: the routed ``v`` networks (one output).
        terminal_reward: ``g`` (a function of a tensor, e.g. ``ModelParams.terminal_reward``).
        horizon: ``T``.
        scale: the reward scale (50).
    """

    def __init__(self, routed: RegimeRouted, terminal_reward: Callable, horizon: float,
                 scale: float) -> None:
        super().__init__()
        self.routed, self.terminal_reward = routed, terminal_reward
        self.horizon, self.scale = float(horizon), float(scale)

    def forward(self, observation: torch.Tensor, regime: torch.Tensor) -> torch.Tensor:
        t, x = observation[..., :1], observation[..., 1:2]
        return self.terminal_reward(x) / self.scale + (self.horizon - t) * self.routed(
            observation, regime
        )


def make_value_network(cfg: ModelConfig, observation_dim: int, terminal_reward: Callable,
                       horizon: float, scale: float, filters: int) -> TensorDictModule:
    """The routed :class:`TerminalValue` writing ``"state_value"`` (``filters``: the number of
    filter coordinates of the observation)."""
    routed = tie_regimes_and_zero_filters(
        routed_mlps(cfg, observation_dim, 1, cfg.value_output_gain), filters
    )
    return TensorDictModule(
        TerminalValue(routed, terminal_reward, horizon, scale),
        in_keys=list(OBSERVATION_KEYS),
        out_keys=[VALUE],
    )


def make_rate_network(cfg: ModelConfig, observation_dim: int, filters: int,
                      output_gain: float = 1.0) -> TensorDictModule:
    """The routed rate ``q(o, v)`` writing ``"rate"``; its output layer has orthogonal gain
    ``output_gain`` (0: a flat start, ``q`` constant and every advantage zero until the rate
    is learned from data)."""
    routed = tie_regimes_and_zero_filters(
        routed_mlps(cfg, observation_dim + N_CONTROLS, 1, output_gain), filters
    )
    return TensorDictModule(RoutedQ(routed), in_keys=[*OBSERVATION_KEYS, CONTROL], out_keys=[RATE])
