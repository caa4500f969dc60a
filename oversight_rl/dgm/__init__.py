"""Full-information benchmarks solved by the Deep Galerkin Method (docs/model.md, section 6).

* :mod:`~oversight_rl.dgm.network`: the gated DGM network and the terminal-condition ansatz;
* :mod:`~oversight_rl.dgm.hjb`: the HJB residuals (Pure Human, oracle), greedy controls,
  quadrature;
* :mod:`~oversight_rl.dgm.collocation`: collocation distributions and the time curriculum;
* :mod:`~oversight_rl.dgm.train`: the training loop, development checkpoints, residual audit;
* :mod:`~oversight_rl.dgm.greedy`: the deployed greedy policy for the evaluator;
* :mod:`~oversight_rl.dgm.checkpoint`: saved (sealed) networks;
  :mod:`~oversight_rl.dgm.config`: the Hydra schemas of ``python -m oversight_rl.solve``.
"""

from oversight_rl.dgm.checkpoint import load_policy, load_solved
from oversight_rl.dgm.collocation import CollocationConfig, CollocationSampler
from oversight_rl.dgm.greedy import GreedyHJBPolicy
from oversight_rl.dgm.hjb import OracleHJB, PureHumanHJB, StatePoints
from oversight_rl.dgm.network import DGMNet, DGMValue
from oversight_rl.dgm.train import TrainConfig, residual_audit, train

__all__ = [
    "CollocationConfig",
    "CollocationSampler",
    "DGMNet",
    "DGMValue",
    "GreedyHJBPolicy",
    "OracleHJB",
    "PureHumanHJB",
    "StatePoints",
    "TrainConfig",
    "load_policy",
    "load_solved",
    "residual_audit",
    "train",
]
