"""Networks shared by every learner: regime-routed networks and the squashed-Gaussian policy."""

from oversight_rl.models.actor_critic import (
    DeterministicPolicy,
    LatentToControls,
    ModelConfig,
    RoutedGaussianParams,
    controls_log_prob,
    latent_to_controls,
    make_actor,
    make_critic,
)
from oversight_rl.models.routed import RegimeRouted, orthogonal_mlp

__all__ = [
    "DeterministicPolicy",
    "LatentToControls",
    "ModelConfig",
    "RegimeRouted",
    "RoutedGaussianParams",
    "controls_log_prob",
    "latent_to_controls",
    "make_actor",
    "make_critic",
    "orthogonal_mlp",
]
