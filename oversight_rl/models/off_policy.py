"""Networks of the off-policy learners (docs/model.md section 7.3), as TorchRL modules.

The off-policy learners act in *normalised* controls ``v in [-1, 1]^3`` (the tensordict key
``"control"``), mapped to the physical controls the environment takes by
:func:`~oversight_rl.models.actor_critic.normalised_to_controls`,
``u = ((v1 + 1)/2, (v2 + 1)/2, 2 (v3 + 1))`` at baseline. Every network is regime-routed
(one independent network per *current* regime):

* :func:`make_q_critic`: ``Q(o, v)`` on the observation and the control (46 + 3 inputs),
  writing ``"state_action_value"``, routed by the regime of the observation it scores;
* :func:`make_tanh_actor` (SAC): a tanh-squashed Gaussian over ``v``; its log-density includes
  the tanh Jacobian (TorchRL's :class:`~torchrl.modules.TanhNormal`), its deterministic action is
  the squashed mean ``tanh(loc)``;
* :func:`make_deterministic_actor` (DDPG): ``v = tanh(mu(o))``.

Both actors start at the configured control centres (``model.action_init`` ...).
:class:`ExplorationPolicy` is the collection policy: uniform ``v`` during the warm-up, then the
SAC sample or DDPG's clipped Gaussian noise, then the physical ``"action"``.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictModuleBase, TensorDictSequential
from torch import nn
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import ProbabilisticActor, TanhNormal

from oversight_rl.models.actor_critic import (
    N_CONTROLS,
    OBSERVATION_KEYS,
    ModelConfig,
    gaussian_params,
    initial_mean_bias,
    normalised_to_controls,
    routed_mlps,
)
from oversight_rl.models.routed import RegimeRouted

CONTROL = "control"  # normalised controls v in [-1, 1]^3
Q_VALUE = "state_action_value"


class RoutedQ(nn.Module):
    """``Q(o, v)``: the routed networks applied to ``[observation, control]``."""

    def __init__(self, routed: RegimeRouted) -> None:
        super().__init__()
        self.routed = routed

    def forward(self, observation, regime, control):
        return self.routed(torch.cat([observation, control], dim=-1), regime)


class RoutedTanhMean(nn.Module):
    """``v = tanh(mu(o))``, routed by regime."""

    def __init__(self, routed: RegimeRouted) -> None:
        super().__init__()
        self.routed = routed

    def forward(self, observation, regime):
        return torch.tanh(self.routed(observation, regime))


def make_q_critic(cfg: ModelConfig, observation_dim: int) -> TensorDictModule:
    """A routed ``Q(o, v)`` writing ``"state_action_value"`` (output gain ``value_output_gain``)."""
    routed = routed_mlps(cfg, observation_dim + N_CONTROLS, 1, cfg.value_output_gain)
    return TensorDictModule(
        RoutedQ(routed), in_keys=[*OBSERVATION_KEYS, CONTROL], out_keys=[Q_VALUE]
    )


def make_tanh_actor(
    cfg: ModelConfig, observation_dim: int, control_high: Sequence[float]
) -> ProbabilisticActor:
    """SAC's routed tanh-squashed Gaussian over ``v``, writing ``"control"``.

    Examples:
        >>> from tensordict import TensorDict
        >>> actor = make_tanh_actor(ModelConfig(), 46, (1.0, 1.0, 4.0))
        >>> td = TensorDict(observation=torch.zeros(2, 46), regime=torch.tensor([[0], [1]]),
        ...                 batch_size=[2])
        >>> with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        ...     normalised_to_controls(actor(td)["control"], torch.tensor([1.0, 1.0, 4.0]))[0]
        tensor([0.5000, 0.5000, 0.1000])
    """
    return ProbabilisticActor(
        gaussian_params(cfg, observation_dim, control_high),
        in_keys=["loc", "scale"],
        out_keys=[CONTROL],
        distribution_class=TanhNormal,
        distribution_kwargs={"low": -1.0, "high": 1.0},
        return_log_prob=False,
        default_interaction_type=ExplorationType.RANDOM,
    )


def make_deterministic_actor(
    cfg: ModelConfig, observation_dim: int, control_high: Sequence[float]
) -> TensorDictModule:
    """DDPG's routed ``v = tanh(mu(o))``, writing ``"control"``."""
    routed = routed_mlps(
        cfg, observation_dim, N_CONTROLS, cfg.actor_output_gain,
        initial_mean_bias(cfg, control_high).float(),
    )
    return TensorDictModule(
        RoutedTanhMean(routed), in_keys=list(OBSERVATION_KEYS), out_keys=[CONTROL]
    )


class NormalisedToControls(nn.Module):
    """``v -> (a, e, nu)`` (:func:`normalised_to_controls` as a module)."""

    def __init__(self, high: Sequence[float]) -> None:
        super().__init__()
        self.register_buffer("high", torch.as_tensor(high, dtype=torch.float32))

    def forward(self, control: torch.Tensor) -> torch.Tensor:
        return normalised_to_controls(control, self.high.to(control.dtype))


def deployment_module(actor: TensorDictModuleBase, control_high: Sequence[float]):
    """The actor followed by the map to the physical ``"action"`` (for evaluation)."""
    to_controls = TensorDictModule(
        NormalisedToControls(control_high), in_keys=[CONTROL], out_keys=["action"]
    )
    return TensorDictSequential(actor, to_controls)


class ExplorationPolicy(TensorDictModuleBase):
    """The collection policy of an off-policy learner.

    ``mode`` is set by the learner before each vector step: ``"uniform"`` (warm-up:
    ``v ~ U[-1, 1]^3``), ``"sample"`` (SAC: a draw of the squashed Gaussian) or ``"noise"``
    (DDPG: ``clip(v + std N(0, 1), -1, 1)`` with the current ``std``). Writes ``"control"`` and
    the physical ``"action"``. Draws come from torch's global generator (seeded by the run).
    """

    def __init__(self, actor: TensorDictModuleBase, control_high: Sequence[float]) -> None:
        super().__init__()
        self.in_keys, self.out_keys = list(OBSERVATION_KEYS), [CONTROL, "action"]
        self.actor = actor
        self.to_controls = NormalisedToControls(control_high)
        self.mode, self.std = "uniform", 0.0

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        observation = tensordict.get("observation")
        if self.mode == "uniform":
            control = torch.rand(
                (*tensordict.batch_size, N_CONTROLS), dtype=observation.dtype
            ) * 2.0 - 1.0
        else:
            interaction = ExplorationType.RANDOM if self.mode == "sample" else (
                ExplorationType.DETERMINISTIC
            )
            with set_exploration_type(interaction):
                control = self.actor(tensordict.select(*OBSERVATION_KEYS)).get(CONTROL)
            if self.mode == "noise":
                control = (control + self.std * torch.randn_like(control)).clamp(-1.0, 1.0)
        tensordict.set(CONTROL, control)
        tensordict.set("action", self.to_controls(control))
        return tensordict
