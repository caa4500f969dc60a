"""Hydra schemas of the DGM benchmark solver (``python -m oversight_rl.solve``).

The yaml files ``conf/solve.yaml``, ``conf/benchmark/*.yaml`` and ``conf/solve/smoke.yaml`` hold
only changes to these defaults.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from hydra.core.config_store import ConfigStore

from oversight_rl.config import register_configs
from oversight_rl.dgm.collocation import CollocationConfig
from oversight_rl.dgm.train import TrainConfig

BENCHMARKS = ("pure_human", "oracle")


@dataclass
class BenchmarkConfig:
    """Which HJB is solved, its networks and its collocation distribution.

    ``offset`` is the ansatz constant ``c`` (spec: -12 Pure Human, -8 oracle);
    ``deploy_quadrature`` the Gauss-Legendre points of the deployed greedy policy.
    """

    name: str = "pure_human"
    width: int = 64
    depth: int = 1
    offset: float = -12.0
    deploy_quadrature: int = 3
    collocation: CollocationConfig = field(default_factory=CollocationConfig)


@dataclass
class SolveConfig(TrainConfig):
    """Training settings plus the development, audit and precision settings.

    ``dev_seed`` must differ from ``eval.seed`` (selection on the evaluation paths would bias
    the reported value) and ``audit_seed`` from ``seed`` (the audit batch is held out).
    ``threads`` sets torch's intra-op threads (None: torch's default); one thread is the
    default because the solver's many small operations slow down by an order of magnitude
    when two threads share two cores with other work.
    """

    dev_paths: int = 512
    dev_seed: int = 1
    audit_points: int = 4096
    audit_seed: int = 99
    audit_quadrature: int = 5
    dtype: str = "float32"
    threads: int | None = 1


def register_solve_configs() -> None:
    """Register ``env``/``eval`` (shared) and the ``benchmark``/``solve`` schemas."""
    register_configs()
    cs = ConfigStore.instance()
    cs.store(group="benchmark", name="schema", node=BenchmarkConfig)
    cs.store(group="solve", name="default", node=SolveConfig)
