"""The CT-DDPG loss (docs/model.md section 7.4) as a TorchRL
:class:`~torchrl.objectives.LossModule`.

A batch is a tensordict ``[segments, max_length]`` of consecutive decisions of one path each,
padded to the longest allowed length, with a boolean ``"segment_mask"`` ``[S, L, 1]`` that is
true on the segment's own decisions (a prefix of each row). With
``V(o) = g(x) / scale + (T - t) v(o)``
(:class:`~oversight_rl.models.continuous_time.TerminalValue`), the rate ``q(o, v)`` and the actor
``mu(o)``, the loss of a segment ``k .. k + l - 1`` is the squared integrated residual

    ( Vbar(o_{k+l}) - V(o_k) + sum_j ( r_run_j / scale - delta * A(o_j, v_j) ) )^2,
    A(o, v) = q(o, v) - q(o, mu(o)),

minimised jointly in ``v`` and ``q`` with the actor held fixed (``centre="policy"``, the
source's loss); ``Vbar`` is the Polyak target
of the value network, or the terminal value ``g(x_T) / scale`` when the segment ends at an
episode's terminal decision. The actor loss is ``-delta * E[q(o, mu(o))]`` over the segments'
decisions, with ``q`` held fixed. Only the value network has a target (TorchRL's
``target_value_network_params``, updated by :class:`~torchrl.objectives.SoftUpdate`); there is
no target actor and no target rate network, and no value estimator.

The source's loss sees the advantages only through their sum, so shifting every replayed
advantage by ``-c`` and raising ``V`` by ``c (T - t)`` leaves it unchanged (docs/model.md
section 7.4). Two variants remove that freedom:

* ``centre="behaviour"``: the advantage is centred on the behaviour distribution,
  ``A(o, v) = q(o, v) - (q(o, clip(mu + n)) + q(o, clip(mu - n))) / 2`` with the antithetic
  pair of the batch's ``"behaviour_noise"`` ``n`` (the exploration std times a standard normal
  draw, per decision; clipped to the control box ``[-1, 1]``), so the replayed advantages
  average zero in every state and ``V`` is the value of the collecting policy;
* ``centre="batch_mean"``: the source's advantage and a penalty ``penalty x (mean_j A_j)^2`` on
  the batch's mean replayed advantage added to ``loss_value``.

Tensordict keys (``set_keys``): ``observation``, ``regime``, ``control`` (the normalised
controls ``v``), ``("next", "observation")``, ``("next", "regime")``,
``("next", "running_reward")`` (the reward without the terminal payoff),
``("next", "terminated")``, ``segment_mask`` and, for ``centre="behaviour"``,
``behaviour_noise``. Outputs: ``loss_value``, ``loss_actor`` and
the diagnostics ``residual_abs``, ``value``, ``advantage``, ``segment_length``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictParams
from tensordict.utils import NestedKey
from torchrl.objectives import LossModule

from oversight_rl.models.continuous_time import RATE, VALUE


class CTDDPGLoss(LossModule):
    """The continuous-time value / advantage-rate loss on segments.

    Args:
        actor_network: writes ``"control"`` from the observation (deterministic).
        value_network: writes ``"state_value"`` ``V(o)`` (its :class:`TerminalValue` module
            provides ``terminal_reward``, ``horizon`` and ``scale``).
        rate_network: writes ``"rate"`` ``q(o, v)`` from the observation and ``"control"``.
        delta: the decision interval (0.05).
        centre: ``"policy"`` (the source's), ``"behaviour"`` or ``"batch_mean"``.
        penalty: the weight of the batch-mean penalty (``centre="batch_mean"`` only).
    """

    CENTRES: ClassVar[tuple[str, ...]] = ("policy", "behaviour", "batch_mean")

    @dataclass
    class _AcceptedKeys:
        """Configurable tensordict keys (see the module docstring)."""

        observation: NestedKey = "observation"
        regime: NestedKey = "regime"
        control: NestedKey = "control"
        running_reward: NestedKey = "running_reward"
        terminated: NestedKey = "terminated"
        segment_mask: NestedKey = "segment_mask"
        behaviour_noise: NestedKey = "behaviour_noise"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    actor_network: TensorDictModule
    value_network: TensorDictModule
    rate_network: TensorDictModule
    actor_network_params: TensorDictParams
    value_network_params: TensorDictParams
    rate_network_params: TensorDictParams
    target_actor_network_params: TensorDictParams  # no target: the detached online ones
    target_value_network_params: TensorDictParams  # the only target
    target_rate_network_params: TensorDictParams  # no target: the detached online ones
    out_keys: ClassVar[list[str]] = [
        "loss_value", "loss_actor", "residual_abs", "value", "advantage", "segment_length"
    ]

    def __init__(
        self,
        actor_network: TensorDictModule,
        value_network: TensorDictModule,
        rate_network: TensorDictModule,
        delta: float,
        centre: str = "policy",
        penalty: float = 0.0,
    ) -> None:
        super().__init__()
        if centre not in self.CENTRES:
            raise ValueError(f"algo.centre={centre!r} is unknown; allowed: {list(self.CENTRES)}")
        self.convert_to_functional(actor_network, "actor_network")
        self.convert_to_functional(value_network, "value_network", create_target_params=True)
        self.convert_to_functional(rate_network, "rate_network")
        terminal = value_network.module
        self.terminal_reward, self.scale = terminal.terminal_reward, terminal.scale
        self.delta = float(delta)
        self.centre, self.penalty = centre, float(penalty)

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        pass  # no value estimator

    def _value(self, tensordict: TensorDictBase, params) -> torch.Tensor:
        with params.to_module(self.value_network):
            return self.value_network(tensordict.copy()).get(VALUE)

    def _rate(self, tensordict: TensorDictBase, control: torch.Tensor, params) -> torch.Tensor:
        keys = self.tensor_keys
        td = tensordict.select(keys.observation, keys.regime).set(keys.control, control)
        with params.to_module(self.rate_network):
            return self.rate_network(td).get(RATE)

    def _centre(self, rows: TensorDictBase, mu: torch.Tensor) -> torch.Tensor:
        """What the replayed rate is measured from: ``q(o, mu)``, or the antithetic mean over
        the behaviour distribution (``centre="behaviour"``)."""
        params = self.rate_network_params
        if self.centre != "behaviour":
            return self._rate(rows, mu, params)
        keys = self.tensor_keys
        noise = rows.get(keys.behaviour_noise)
        pair = torch.cat([(mu + noise).clamp(-1.0, 1.0), (mu - noise).clamp(-1.0, 1.0)])
        states = rows.select(keys.observation, keys.regime)
        both = self._rate(torch.cat([states, states]), pair, params)
        return 0.5 * (both[: len(rows)] + both[len(rows):])

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        keys = self.tensor_keys
        mask = tensordict.get(keys.segment_mask).squeeze(-1)  # [S, L]
        lengths = mask.sum(-1)  # [S]
        segments = torch.arange(mask.shape[0], device=mask.device)
        rows = tensordict[mask]  # the segments' decisions, [M]
        owner = segments[:, None].expand_as(mask)[mask]  # segment of each row

        start = tensordict[:, 0].select(keys.observation, keys.regime)
        value = self._value(start, self.value_network_params)  # V(o_k), [S, 1]
        end = tensordict.get("next")[segments, lengths - 1]
        with torch.no_grad():
            target = self._value(
                end.select(keys.observation, keys.regime), self.target_value_network_params
            )
            x_end = end.get(keys.observation)[..., 1:2]
            target = torch.where(
                end.get(keys.terminated), self.terminal_reward(x_end) / self.scale, target
            )
            with self.actor_network_params.to_module(self.actor_network):
                mu = self.actor_network(rows.select(keys.observation, keys.regime)).get(
                    keys.control
                )
        taken = self._rate(rows, rows.get(keys.control), self.rate_network_params)
        advantage = taken - self._centre(rows, mu)  # A(o_j, v_j), [M, 1]
        increments = (
            rows.get(("next", keys.running_reward)) / self.scale - self.delta * advantage
        )
        integral = torch.zeros_like(value).index_add(0, owner, increments)
        residual = target - value + integral
        loss_value = residual.pow(2).mean()
        if self.centre == "batch_mean":
            loss_value = loss_value + self.penalty * advantage.mean().pow(2)

        with self.actor_network_params.to_module(self.actor_network):
            policy = self.actor_network(rows.select(keys.observation, keys.regime)).get(
                keys.control
            )
        loss_actor = -self.delta * self._rate(
            rows, policy, self.rate_network_params.detach()
        ).mean()
        return TensorDict(
            {
                "loss_value": loss_value,
                "loss_actor": loss_actor,
                "residual_abs": residual.detach().abs().mean(),
                "value": value.detach().mean(),
                "advantage": advantage.detach().mean(),
                "segment_length": lengths.float().mean(),
            },
            batch_size=[],
        )
