"""SAC and Hawkes-SAC (docs/model.md section 7.3): TorchRL's SACLoss on regime-routed networks.

A tanh-squashed Gaussian actor over the normalised controls (log-density of the *squashed*
distribution, tanh Jacobian included; log-std clipped to ``[model.log_std_min,
model.log_std_max]``, initially ``model.log_std_init``), twin critics ``Q(o, v)`` per regime (two
networks built apart, each orthogonally initialised) with Polyak target critics, and a learned
temperature: it starts at ``alpha_init`` (0.01) and follows ``-log alpha (log pi + target_entropy)``
with Adam at ``alpha_lr``, clamped to ``[alpha_min, alpha_max]`` after each update. The critic
target of a transition is

    r / 50 + gamma (1 - terminated) (min_i Qbar_i(o', v') - alpha log pi(v' | o')),
    v' ~ pi(. | o'),

with the actor and the target critics of the next observation's regime. Deployment uses the
squashed mean ``tanh(loc)``. The replay, warm-up and targets are
:class:`~oversight_rl.algorithms.off_policy.OffPolicyLearner`'s.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from torchrl.objectives import SACLoss

from oversight_rl.algorithms.base import TRAIN_REWARD
from oversight_rl.algorithms.off_policy import OffPolicyConfig, OffPolicyLearner, scheduled_adam
from oversight_rl.common.checks import check_range
from oversight_rl.models.actor_critic import ModelConfig
from oversight_rl.models.off_policy import CONTROL, Q_VALUE, make_q_critic, make_tanh_actor

LOSS_METRICS = ("loss_actor", "loss_qvalue", "loss_alpha", "alpha", "entropy")


@dataclass
class SACConfig(OffPolicyConfig):
    """SAC's settings beside the :class:`OffPolicyConfig` ones."""

    name: str = "hawkes_sac"
    label: str = "Hawkes-SAC"
    learner: str = "sac"
    alpha_init: float = 0.01
    alpha_min: float = 1e-5
    alpha_max: float = 0.2
    alpha_lr: float = 3e-4
    target_entropy: float = -3.0

    def __post_init__(self) -> None:
        super().__post_init__()
        check_range("algo.alpha_min", self.alpha_min, 0.0, low_open=True)
        check_range("algo.alpha_max", self.alpha_max, self.alpha_min)
        check_range("algo.alpha_init", self.alpha_init, self.alpha_min, self.alpha_max)
        check_range("algo.alpha_lr", self.alpha_lr, 0.0, low_open=True)


class SAC(OffPolicyLearner):
    """Soft actor-critic with twin routed critics and a clamped learned temperature.

    Examples:
        >>> sac = SAC(SACConfig(), ModelConfig(), 46, (1.0, 1.0, 4.0))
        >>> round(sac.alpha, 6)
        0.01
    """

    def __init__(
        self,
        config: SACConfig,
        model: ModelConfig,
        observation_dim: int,
        control_high: Sequence[float],
    ) -> None:
        super().__init__(config, model, observation_dim, control_high)
        self.actor = make_tanh_actor(model, observation_dim, control_high)
        # two critics built apart, each with the project's orthogonal initialisation: given one
        # network, TorchRL would redraw the copies' weights uniformly between its min and max
        self.loss = SACLoss(
            self.actor,
            [make_q_critic(model, observation_dim) for _ in range(2)],
            num_qvalue_nets=2,
            loss_function="l2",
            alpha_init=config.alpha_init,
            min_alpha=config.alpha_min,
            max_alpha=config.alpha_max,
            target_entropy=config.target_entropy,
            delay_qvalue=True,
            deactivate_vmap=True,  # routed networks select rows by regime, which vmap cannot batch
        )
        self.loss.set_keys(action=CONTROL, reward=TRAIN_REWARD)
        self._one_step_targets()
        self.optimisers = {
            "actor": scheduled_adam(self.loss.actor_network_params.values(True, True),
                                    config.actor_lr),
            "critic": scheduled_adam(self.loss.qvalue_network_params.values(True, True),
                                     config.critic_lr),
        }
        # the temperature keeps its own rate, outside the c(n) schedule
        self.alpha_optim = torch.optim.Adam([self.loss.log_alpha], lr=config.alpha_lr)
        self._finish()

    @property
    def alpha(self) -> float:
        return float(self.loss.log_alpha.detach().exp())

    def final_state(self) -> dict[str, float]:
        return {**super().final_state(), "alpha": self.alpha}

    def exploration(self, transitions: int, total: int) -> tuple[str, float]:
        return "sample", 0.0

    def critic_value(self, batch: TensorDictBase) -> torch.Tensor:
        """The mean of the twin critics' ``Q(o, v)``."""
        loss = self.loss
        td = batch.select(*loss.qvalue_network.in_keys)
        values = []
        for params in loss.qvalue_network_params.unbind(0):
            with params.to_module(loss.qvalue_network):
                values.append(loss.qvalue_network(td.copy()).get(Q_VALUE))
        return torch.stack(values).mean(0)

    def gradient_step(self, batch: TensorDictBase) -> dict[str, float]:
        out = self.loss(batch)
        self.alpha_optim.zero_grad(set_to_none=True)
        self._step(out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"])
        self.alpha_optim.step()
        with torch.no_grad():  # the clamp after each update
            self.loss.log_alpha.clamp_(
                math.log(self.config.alpha_min), math.log(self.config.alpha_max)
            )
        metrics = {k: float(out[k].detach()) for k in LOSS_METRICS}
        metrics["alpha"] = self.alpha
        return metrics

    def state_dict(self) -> dict:
        return {**super().state_dict(), "alpha_optim": self.alpha_optim.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        super().load_state_dict(state)
        if "alpha_optim" in state:
            self.alpha_optim.load_state_dict(state["alpha_optim"])
