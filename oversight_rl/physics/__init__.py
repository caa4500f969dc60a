"""The model and its numerical protocol, in plain tensors: parameters, the power-law kernel's
exponential-mixture fit, counter-based common noise, the nominal AI recommender, the batched
microstep simulator (one agent or a network of agents) and the regimes."""

from oversight_rl.physics.network import Network
from oversight_rl.physics.params import CHANNELS, REWARD_COMPONENTS, ModelParams
from oversight_rl.physics.regimes import AI, HUMAN, STARTS, initial_regimes

__all__ = ["AI", "CHANNELS", "HUMAN", "REWARD_COMPONENTS", "STARTS", "ModelParams", "Network",
           "initial_regimes"]
