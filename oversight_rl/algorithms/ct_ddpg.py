"""CT-DDPG and Hawkes-CT-DDPG (docs/model.md section 7.4): the continuous-time value /
advantage-rate learner on :class:`~oversight_rl.algorithms.ct_ddpg_loss.CTDDPGLoss`.

Per regime: a value network inside ``V(o) = g(x)/50 + (T - t) v(o)``, a rate network
``q(o, v)`` (46 + 3 inputs) and a deterministic actor ``v = tanh(mu(o))``; the two regime
networks start as identical copies and the first-layer weights on the 40 filter coordinates
start at zero (both then learn). The actor starts at the Human action and effort centres
``algo.action_init`` (0.35) and ``algo.effort_init`` (0.45) and the switching centre
``model.switch_rate_init`` (0.1). Replay: :class:`~oversight_rl.algorithms.segments.SegmentReplay`
of ``buffer_size / envs`` vector steps; each update draws ``minibatch_size / E[l]`` segments
(``l ~ U{segment_min .. segment_max}``, 341 segments of 12 decisions on average, i.e. about
4,096 decisions as the other learners' minibatches). One optimiser step of value and rate (on
``loss_value``) and of the actor (on ``loss_actor``) per update, then the Polyak update of the
value network's target. Exploration, warm-up, update-to-data ratio, learning rates and
checkpoints are DDPG's (:class:`~oversight_rl.algorithms.ddpg.DDPGConfig`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase

from oversight_rl.algorithms.ct_ddpg_loss import CTDDPGLoss
from oversight_rl.algorithms.ddpg import DDPG, DDPGConfig
from oversight_rl.algorithms.off_policy import OffPolicyLearner, scheduled_adam
from oversight_rl.algorithms.segments import SegmentReplay
from oversight_rl.common.checks import check_range
from oversight_rl.models.actor_critic import N_CONTROLS, ModelConfig
from oversight_rl.models.continuous_time import (
    make_rate_network,
    make_value_network,
    tie_regimes_and_zero_filters,
)
from oversight_rl.models.off_policy import CONTROL, make_deterministic_actor
from oversight_rl.physics.params import ModelParams

LOSS_METRICS = ("loss_value", "loss_actor", "residual_abs", "value", "advantage", "segment_length")
SEGMENT_KEYS = (
    "observation",
    "regime",
    CONTROL,
    ("next", "observation"),
    ("next", "regime"),
    ("next", "running_reward"),
    ("next", "terminated"),
)


@dataclass
class CTDDPGConfig(DDPGConfig):
    """CT-DDPG's settings beside DDPG's: the segment lengths, the actor's initial Human
    action and effort centres (they replace ``model.action_init`` and ``model.effort_init``,
    which must then stay at their defaults), the orthogonal gain of the rate network's output
    layer (0: a flat start) and the number of updates of value and rate before the actor's
    first step. The rate network starts flat and the actor waits for 1,536 updates (the first
    development interval), chosen on development paths (outputs/reports/tuning)."""

    name: str = "hawkes_ct_ddpg"
    label: str = "Hawkes-CT-DDPG"
    learner: str = "ct_ddpg"
    segment_min: int = 4
    segment_max: int = 20
    action_init: float = 0.35
    effort_init: float = 0.45
    rate_output_gain: float = 0.0
    actor_delay_updates: int = 1536
    centre: str = "policy"
    penalty: float = 0.0

    def __post_init__(self) -> None:
        super().__post_init__()
        check_range("algo.rate_output_gain", self.rate_output_gain, 0.0)
        check_range("algo.actor_delay_updates", self.actor_delay_updates, 0, integer=True)
        if self.centre not in CTDDPGLoss.CENTRES:
            raise ValueError(
                f"algo.centre={self.centre!r} is unknown; allowed: {list(CTDDPGLoss.CENTRES)}"
            )
        if self.centre == "batch_mean":
            check_range("algo.penalty", self.penalty, 0.0, low_open=True)
        elif self.penalty != 0.0:
            raise ValueError(
                f"algo.penalty={self.penalty} is not used with algo.centre={self.centre}; "
                "allowed: 0 (or algo.centre=batch_mean)"
            )
        check_range("algo.segment_min", self.segment_min, 1, integer=True)
        check_range("algo.segment_max", self.segment_max, self.segment_min, integer=True)
        if self.segment_max > self.warmup_steps:
            raise ValueError(
                f"algo.segment_max={self.segment_max} is out of range; allowed: "
                f"[{self.segment_min}, {self.warmup_steps}] (the replay holds algo.warmup_steps "
                "vector steps when the updates start)"
            )

    @property
    def segments(self) -> int:
        """Segments per update: ``minibatch_size`` over the mean segment length."""
        return max(1, round(2 * self.minibatch_size / (self.segment_min + self.segment_max)))


class CTDDPG(OffPolicyLearner):
    """The continuous-time value / advantage-rate learner with segment replay.

    Examples:
        >>> learner = CTDDPG(CTDDPGConfig(), ModelConfig(), 46, (1.0, 1.0, 4.0), ModelParams())
        >>> learner.config.segments
        341
    """

    uses_params = True
    replay_keys = SEGMENT_KEYS
    rollout_keys = (*OffPolicyLearner.rollout_keys, ("next", "running_reward"))

    def __init__(
        self,
        config: CTDDPGConfig,
        model: ModelConfig,
        observation_dim: int,
        control_high: Sequence[float],
        params: ModelParams | None = None,
    ) -> None:
        super().__init__(config, model, observation_dim, control_high)
        params = params or ModelParams()
        self.check_centres(config, model, control_high)
        actor_model = dataclasses.replace(
            model, action_init=config.action_init, effort_init=config.effort_init
        )
        self.actor = make_deterministic_actor(actor_model, observation_dim, control_high)
        filters = 2 * int(params.n_filters)  # the observation's filter coordinates
        tie_regimes_and_zero_filters(self.actor.module.routed, filters)
        self.loss = CTDDPGLoss(
            self.actor,
            make_value_network(
                model, observation_dim, params.terminal_reward, params.horizon,
                config.reward_scale, filters,
            ),
            make_rate_network(model, observation_dim, filters, config.rate_output_gain),
            delta=params.decision_interval,
            centre=config.centre,
            penalty=config.penalty,
        )
        self.optimisers = {
            "actor": scheduled_adam(self.loss.actor_network_params.values(True, True),
                                    config.actor_lr),
            "critic": scheduled_adam(
                [*self.loss.value_network_params.values(True, True),
                 *self.loss.rate_network_params.values(True, True)],
                config.critic_lr,
            ),
        }
        self._finish()

    @classmethod
    def check_settings(cls, config, model, control_high, envs, total_transitions) -> None:
        """DDPG's checks, a segment fits in the replay, and :meth:`check_centres`."""
        super().check_settings(config, model, control_high, envs, total_transitions)
        if config.buffer_size // envs < config.segment_max:
            raise ValueError(
                f"algo.buffer_size={config.buffer_size} is out of range; allowed: at least "
                f"algo.segment_max x collector.envs = {config.segment_max * envs} (a segment "
                "needs that many vector steps in the replay)"
            )
        cls.check_centres(config, model, control_high)

    @staticmethod
    def check_centres(
        config: CTDDPGConfig, model: ModelConfig, control_high: Sequence[float]
    ) -> None:
        """The actor's Human centres are ``algo.action_init``/``algo.effort_init``, inside the
        control box; a changed ``model.action_init``/``model.effort_init`` would be ignored, so
        it is refused."""
        defaults = ModelConfig()
        for name, high in zip(("action_init", "effort_init"), control_high):
            check_range(f"algo.{name}", getattr(config, name), 0.0, high, low_open=True,
                        high_open=True)
            if getattr(model, name) != getattr(defaults, name):
                raise ValueError(
                    f"model.{name}={getattr(model, name)} is not used by {config.label}; set "
                    f"algo.{name} instead (default {getattr(config, name)})"
                )

    def make_replay(self, generator: torch.Generator) -> SegmentReplay:
        c = self.config
        return SegmentReplay(
            capacity=c.buffer_size, min_length=c.segment_min,
            max_length=c.segment_max, segments=c.segments, keys=self.replay_keys,
            generator=generator,
        )

    def _replay_data(self, rollout: TensorDictBase) -> TensorDictBase:
        return rollout  # the ring keeps the [envs, decisions] layout

    exploration = DDPG.exploration  # the same clipped Gaussian noise and schedule

    def critic_value(self, batch: TensorDictBase) -> torch.Tensor:
        """``V(o)`` (the value of the state; the control's advantage is a rate)."""
        return self.loss._value(batch.select("observation", "regime"),
                                self.loss.value_network_params)

    def gradient_step(self, batch: TensorDictBase) -> dict[str, float]:
        if self.config.centre == "behaviour":  # the antithetic draws of the current noise
            noise = torch.randn((*batch.shape, N_CONTROLS), generator=self.generator)
            batch.set("behaviour_noise", self.collection_policy.std * noise)
        out = self.loss(batch)
        if self.updates < self.config.actor_delay_updates:  # the actor waits for the critic
            self._step(out["loss_value"], ("critic",))
        else:
            self._step(out["loss_value"] + out["loss_actor"])
        return {k: float(out[k].detach()) for k in LOSS_METRICS}
