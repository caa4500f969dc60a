"""Hydra schemas of the DGM benchmark solver (``python -m oversight_rl.solve``).

The yaml files ``conf/solve.yaml``, ``conf/benchmark/*.yaml`` and ``conf/solve/smoke.yaml`` hold
only changes to these defaults.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from oversight_rl.common.checks import check_range, check_seed
from oversight_rl.dgm.collocation import CollocationConfig
from oversight_rl.dgm.train import TrainConfig
from oversight_rl.envs.factory import torch_dtype
from oversight_rl.physics.threads import resolve_threads

BENCHMARKS = ("pure_human", "oracle")
LABELS = {"pure_human": "Pure Human", "oracle": "Oracle"}  # names in tables and figures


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

    def __post_init__(self) -> None:
        if self.name not in BENCHMARKS:
            raise ValueError(
                f"benchmark.name={self.name!r} is unknown; allowed: {list(BENCHMARKS)}"
            )
        for name in ("width", "depth", "deploy_quadrature"):
            check_range(f"benchmark.{name}", getattr(self, name), 1, integer=True)


@dataclass
class SolveConfig(TrainConfig):
    """Training settings plus the development, audit and precision settings.

    ``dev_seed`` must differ from ``eval.seed`` (selection on the evaluation paths would bias
    the reported value) and ``audit_seed`` from ``seed`` (the audit batch is held out).
    ``threads`` sets torch's intra-op threads (``auto``: every usable core; None: torch's
    default); the committed solves used the default, one (with spinning OpenMP workers, two
    threads beside other work slowed the solver's many small operations by an order of
    magnitude). ``kernel_threads``: the threads of the compiled microsteps of its evaluations
    (``env.microstep=compiled``; None: as torch).
    """

    dev_paths: int = 512
    dev_seed: int = 1
    audit_points: int = 4096
    audit_seed: int = 99
    audit_quadrature: int = 5
    dtype: str = "float32"
    threads: Any = 1  # an integer, "auto" or None (oversight_rl.physics.threads)
    kernel_threads: Any = None

    def __post_init__(self) -> None:
        super().__post_init__()
        check_range("solve.dev_paths", self.dev_paths, 2, integer=True)
        check_seed("solve.dev_seed", self.dev_seed)
        check_range("solve.audit_points", self.audit_points, 1, integer=True)
        check_range("solve.audit_quadrature", self.audit_quadrature, 1, integer=True)
        torch_dtype(self.dtype, "solve.dtype")
        for name in ("threads", "kernel_threads"):
            resolve_threads(getattr(self, name), f"solve.{name}")
        if self.audit_seed == self.seed:
            raise ValueError(
                f"solve.audit_seed={self.audit_seed} equals solve.seed; allowed: any other "
                "integer (the audit batch must be held out)"
            )
