"""The squashed-Gaussian policy and the critic of docs/model.md section 7.1, as TorchRL modules.

The actor samples a *latent* ``y ~ N(mean, diag(exp(2 logstd)))`` from a TorchRL
:class:`~torchrl.modules.ProbabilisticActor` with an :class:`~torchrl.modules.IndependentNormal`
distribution, and :class:`LatentToControls` maps it to the physical controls the environment
takes,

    (a, e, nu) = (a_max (1 + tanh y1) / 2, e_max (1 + tanh y2) / 2, nu_max (1 + tanh y3) / 2),

i.e. ``((1 + tanh y1)/2, (1 + tanh y2)/2, 2 (1 + tanh y3))`` at baseline. The loss sees ``y``
and the Gaussian, so

* the stored and the recomputed log-probabilities agree exactly (no ``atanh`` of a saturated
  action, unlike TanhNormal);
* the entropy is the Gaussian's closed form ``sum_j (logstd_j + 0.5 log(2 pi e))`` (TorchRL does
  not sample it);
* the log-likelihood of the physical controls, which includes the tanh Jacobian
  (:func:`controls_log_prob`), differs from the latent one by a term that does not depend on the
  parameters, so it cancels in the PPO ratio.

Deterministic evaluation (TorchRL's ``ExplorationType.DETERMINISTIC``) uses the Gaussian mean;
the switching intensity it commits is still realised at random by the environment.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import IndependentNormal, ProbabilisticActor, ValueOperator

from oversight_rl.envs.policy import Policy
from oversight_rl.models.routed import RegimeRouted, orthogonal_mlp

ACTIVATIONS = {"silu": nn.SiLU, "tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU}
N_REGIMES = 2  # 0 Human, 1 AI
N_CONTROLS = 3  # a, e, nu
OBSERVATION_KEYS = ("observation", "regime")


@dataclass
class ModelConfig:
    """Network sizes and initialisation (docs/model.md section 7.1); the Hydra ``model`` group.

    The initial controls set the actor's output biases: the mean of latent ``j`` starts at
    ``atanh(2 u_j / u_max_j - 1)``, so the controls of the mean latent are the given values
    (``nu`` near 0.1 gives the spec's switching bias ``atanh(-0.95)``).
    """

    hidden: list[int] = field(default_factory=lambda: [128, 128])
    activation: str = "silu"
    hidden_gain: float = math.sqrt(2.0)
    actor_output_gain: float = 0.01
    value_output_gain: float = 1.0
    log_std_init: float = -0.7
    log_std_min: float = -5.0
    log_std_max: float = 1.0
    action_init: float = 0.5
    effort_init: float = 0.5
    switch_rate_init: float = 0.1

    def __post_init__(self) -> None:
        check_model_config(self)


def check_model_config(cfg: ModelConfig) -> None:
    """Validate a model config; raises ``ValueError`` naming the field and its range."""
    if not cfg.hidden or any(int(w) < 1 for w in cfg.hidden):
        raise ValueError(
            f"model.hidden={list(cfg.hidden)} is invalid; allowed: non-empty list of integers >= 1"
        )
    if cfg.activation not in ACTIVATIONS:
        raise ValueError(
            f"model.activation={cfg.activation!r} is unknown; allowed: {sorted(ACTIVATIONS)}"
        )
    if not cfg.log_std_min < cfg.log_std_max:
        raise ValueError(
            f"model.log_std_min={cfg.log_std_min} must be below model.log_std_max={cfg.log_std_max}"
        )
    if not cfg.log_std_min <= cfg.log_std_init <= cfg.log_std_max:
        raise ValueError(
            f"model.log_std_init={cfg.log_std_init} is out of range; allowed: "
            f"[{cfg.log_std_min}, {cfg.log_std_max}]"
        )
    for name in ("hidden_gain", "actor_output_gain", "value_output_gain"):
        if not getattr(cfg, name) > 0:
            raise ValueError(
                f"model.{name}={getattr(cfg, name)} is out of range; allowed: (0, inf)"
            )


def check_model_controls(cfg: ModelConfig, control_high: Sequence[float]) -> None:
    """The initial controls must lie strictly inside the control box ``(0, high)``."""
    for name, high in zip(("action_init", "effort_init", "switch_rate_init"), control_high):
        value = getattr(cfg, name)
        if not 0 < value < high:
            raise ValueError(f"model.{name}={value} is out of range; allowed: (0, {high:g})")


def latent_to_controls(latent: torch.Tensor, high: torch.Tensor) -> torch.Tensor:
    """Physical controls ``u_j = high_j (1 + tanh y_j) / 2`` of latents ``y`` (``[..., 3]``).

    The result lies in ``[0, high_j]`` exactly (also in float32), so the environment's box check
    never fires on a squashed sample.

    Examples:
        >>> high = torch.tensor([1.0, 1.0, 4.0])
        >>> latent_to_controls(torch.tensor([0.0, 0.0, math.atanh(-0.95)]), high)
        tensor([0.5000, 0.5000, 0.1000])
    """
    return normalised_to_controls(torch.tanh(latent), high)


def normalised_to_controls(normalised: torch.Tensor, high: torch.Tensor) -> torch.Tensor:
    """Physical controls ``u_j = high_j (1 + v_j) / 2`` of normalised controls ``v in [-1, 1]``
    (the off-policy learners' action coordinates)."""
    return (1.0 + normalised) * 0.5 * high


def controls_log_prob(latent: torch.Tensor, latent_log_prob: torch.Tensor, high: torch.Tensor):
    """Log-density of the physical controls: the latent log-density minus the log-Jacobian.

    ``log p_u(u) = log p_y(y) - sum_j log(high_j / 2 (1 - tanh(y_j)^2))``, with the stable form
    ``log(1 - tanh(y)^2) = 2 (log 2 - y - softplus(-2 y))``.

    Args:
        latent: ``[..., 3]`` latents.
        latent_log_prob: ``[...]`` their Gaussian log-density.
        high: ``[3]`` upper bounds of the controls.
    """
    log_jacobian = torch.log(high / 2) + 2.0 * (
        math.log(2.0) - latent - nn.functional.softplus(-2.0 * latent)
    )
    return latent_log_prob - log_jacobian.sum(-1)


class RoutedGaussianParams(nn.Module):
    """Regime-routed actor networks returning the Gaussian's ``(loc, scale)``.

    Each network outputs 3 means and 3 log-stds; the log-std is clipped to
    ``[log_std_min, log_std_max]`` and ``scale = exp(logstd)``.

    Args:
        routed: the routed networks (``2 * n_controls`` outputs).
        log_std_min, log_std_max: the clip of the log-std.
    """

    def __init__(self, routed: RegimeRouted, log_std_min: float, log_std_max: float) -> None:
        super().__init__()
        self.routed = routed
        self.log_std_min, self.log_std_max = float(log_std_min), float(log_std_max)

    def forward(self, observation: torch.Tensor, regime: torch.Tensor):
        loc, log_std = self.routed(observation, regime).chunk(2, dim=-1)
        return loc, log_std.clamp(self.log_std_min, self.log_std_max).exp()


class LatentToControls(nn.Module):
    """``latent -> (a, e, nu)``; the squashing of :func:`latent_to_controls` as a module.

    Args:
        high: upper bounds ``(a_max, e_max, nu_max)`` of the controls.
    """

    def __init__(self, high: Sequence[float]) -> None:
        super().__init__()
        self.register_buffer("high", torch.as_tensor(high, dtype=torch.float32))

    def forward(self, latent: torch.Tensor) -> torch.Tensor:
        return latent_to_controls(latent, self.high.to(latent.dtype))


def _activation(cfg: ModelConfig) -> type[nn.Module]:
    return ACTIVATIONS[cfg.activation]


def initial_mean_bias(cfg: ModelConfig, control_high: Sequence[float]) -> torch.Tensor:
    """The actor's output bias that puts the initial controls at the configured centres:
    ``atanh(2 u_j / u_max_j - 1)`` (``nu`` near 0.1 gives ``atanh(-0.95)``)."""
    check_model_controls(cfg, control_high)
    high = torch.as_tensor(control_high, dtype=torch.float64)
    inits = torch.tensor(
        [cfg.action_init, cfg.effort_init, cfg.switch_rate_init], dtype=torch.float64
    )
    return torch.atanh(2.0 * inits / high - 1.0)


def routed_mlps(cfg: ModelConfig, in_features: int, out_features: int, output_gain: float,
                output_bias: float | torch.Tensor = 0.0) -> RegimeRouted:
    """One :func:`orthogonal_mlp` of the model config per regime."""
    return RegimeRouted.build(
        N_REGIMES,
        lambda: orthogonal_mlp(
            in_features, out_features, cfg.hidden, _activation(cfg), cfg.hidden_gain,
            output_gain, output_bias,
        ),
    )


def gaussian_params(cfg: ModelConfig, observation_dim: int, control_high: Sequence[float]):
    """The routed networks writing the Gaussian's ``"loc"`` and ``"scale"`` (PPO's latent,
    SAC's pre-tanh Gaussian), initialised at the configured control centres."""
    bias = torch.cat(
        [
            initial_mean_bias(cfg, control_high),
            torch.full((N_CONTROLS,), float(cfg.log_std_init), dtype=torch.float64),
        ]
    )
    routed = routed_mlps(cfg, observation_dim, 2 * N_CONTROLS, cfg.actor_output_gain,
                         bias.float())
    return TensorDictModule(
        RoutedGaussianParams(routed, cfg.log_std_min, cfg.log_std_max),
        in_keys=list(OBSERVATION_KEYS),
        out_keys=["loc", "scale"],
    )


def make_actor(cfg: ModelConfig, observation_dim: int, control_high: Sequence[float]):
    """The routed squashed-Gaussian actor.

    Returns:
        ``(actor, policy)``: ``actor`` is the :class:`~torchrl.modules.ProbabilisticActor`
        that writes ``"loc"``, ``"scale"``, ``"latent"`` and ``"latent_log_prob"`` (what the PPO
        loss uses); ``policy`` is ``actor`` followed by :class:`LatentToControls` and also
        writes the physical ``"action"`` (what the environment takes).

    Examples:
        >>> from tensordict import TensorDict
        >>> actor, policy = make_actor(ModelConfig(), 46, (1.0, 1.0, 4.0))
        >>> td = TensorDict(observation=torch.zeros(4, 46),
        ...                 regime=torch.tensor([[0], [1], [0], [1]]), batch_size=[4])
        >>> with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        ...     policy(td)["action"][0]
        tensor([0.5000, 0.5000, 0.1000])
    """
    params = gaussian_params(cfg, observation_dim, control_high)
    actor = ProbabilisticActor(
        params,
        in_keys=["loc", "scale"],
        out_keys=["latent"],
        distribution_class=IndependentNormal,
        return_log_prob=True,
        default_interaction_type=ExplorationType.RANDOM,
    )
    controls = TensorDictModule(
        LatentToControls(control_high), in_keys=["latent"], out_keys=["action"]
    )
    return actor, TensorDictSequential(actor, controls)


def make_critic(cfg: ModelConfig, observation_dim: int) -> ValueOperator:
    """The routed critic: one value network per regime, writing ``"state_value"``.

    Examples:
        >>> from tensordict import TensorDict
        >>> critic = make_critic(ModelConfig(), 46)
        >>> regime = torch.zeros(3, 1, dtype=torch.long)
        >>> td = TensorDict(observation=torch.zeros(3, 46), regime=regime,
        ...                 batch_size=[3])
        >>> critic(td)["state_value"].shape
        torch.Size([3, 1])
    """
    routed = routed_mlps(cfg, observation_dim, 1, cfg.value_output_gain)
    return ValueOperator(routed, in_keys=list(OBSERVATION_KEYS), out_keys=["state_value"])


class DeterministicPolicy(Policy):
    """A trained policy for the evaluator: Gaussian mean, squashed to the physical controls.

    Args:
        policy: the actor followed by :class:`LatentToControls` (from :func:`make_actor`).
        filters: whether the policy was trained on the Hawkes filter bank (the evaluator must
            then compute it; ``False``: the filter coordinates must stay zero, and a call with
            non-zero ``"filters"`` raises ``ValueError``).
        name: the label in tables and figures.

    Examples:
        >>> _, module = make_actor(ModelConfig(), 46, (1.0, 1.0, 4.0))
        >>> DeterministicPolicy(module, filters=True, name="Hawkes-PPO")
        Hawkes-PPO
    """

    filters_key: str | tuple[str, ...] = "filters"  # where the env writes the filter bank

    def __init__(self, policy: TensorDictModule, filters: bool, name: str) -> None:
        self.module, self.filters, self.name = policy, bool(filters), name

    def __call__(self, tensordict: TensorDictBase) -> TensorDictBase:
        if not self.filters:
            filters = tensordict.get(self.filters_key, None)
            if filters is not None and bool(filters.any()):
                raise ValueError(
                    f"{self.name} was trained without the Hawkes filter bank but receives "
                    "non-zero filters; evaluate it with Evaluator(..., filters=policy.filters)"
                )
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            return self.module(tensordict)

    def __repr__(self) -> str:
        return self.name
