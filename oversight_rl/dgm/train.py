"""Training of the DGM value networks: curriculum, schedule, development checkpoints, audit.

:func:`train` runs Adam on the HJB loss of a :class:`~oversight_rl.dgm.hjb.BenchmarkHJB` with
the spec's settings (section 6): ``updates`` updates at batch ``batch_size``, learning rate
``lr (floor + (1 - floor) (1 + cos(pi n / N)) / 2)``, gradient-norm cap 10, the time curriculum
of :class:`~oversight_rl.dgm.collocation.CollocationSampler`. Every ``dev_interval`` updates
(and after the last one) a development callback deploys the greedy policy in the simulator;
the checkpoint with the best development value is kept. :func:`residual_audit` measures the
residual on a held-out batch with the audit quadrature.
"""

from __future__ import annotations

import copy
import math
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import torch
from tqdm.auto import tqdm

from oversight_rl.common.checks import check_range, check_seed
from oversight_rl.common.schedule import cosine_factor
from oversight_rl.dgm.collocation import CollocationSampler
from oversight_rl.dgm.hjb import REGIME_NAMES, BenchmarkHJB, StatePoints

DevCallback = Callable[[], dict[str, float]]  # -> {start: mean objective on the dev paths}


@dataclass
class TrainConfig:
    """Optimisation settings (defaults: docs/model.md section 6)."""

    updates: int = 6000
    batch_size: int = 512
    learning_rate: float = 1e-3
    lr_floor: float = 0.1
    grad_clip: float = 10.0
    residual_scale: float = 10.0
    quadrature: int = 3
    dev_interval: int = 1000
    seed: int = 0
    progress: bool = True

    def __post_init__(self) -> None:
        for name in ("updates", "batch_size", "dev_interval", "quadrature"):
            check_range(f"solve.{name}", getattr(self, name), 1, integer=True)
        for name in ("learning_rate", "grad_clip", "residual_scale"):
            check_range(f"solve.{name}", getattr(self, name), 0.0, low_open=True)
        check_range("solve.lr_floor", self.lr_floor, 0.0, 1.0)
        check_seed("solve.seed", self.seed)


@dataclass
class TrainResult:
    """What :func:`train` returns; the networks hold the selected checkpoint.

    Attributes:
        curve: one row per update (``update``, ``loss``, ``lr``, ``horizon``, ``grad_norm``).
        dev: one row per development evaluation (``update``, ``score`` and one value per start).
        best_update: update count of the selected checkpoint.
        best_score: its development score (equal-weight mean over the starts).
        train_seconds: wall time of the updates alone (no development evaluations).
        dev_seconds: wall time of the development evaluations.
    """

    curve: list[dict] = field(default_factory=list)
    dev: list[dict] = field(default_factory=list)
    best_update: int = 0
    best_score: float = -math.inf
    train_seconds: float = 0.0
    dev_seconds: float = 0.0

    @property
    def seconds_per_update(self) -> float:
        return self.train_seconds / max(len(self.curve), 1)


def train(
    hjb: BenchmarkHJB,
    values: torch.nn.ModuleList,
    sampler: CollocationSampler,
    config: TrainConfig,
    dev_callback: DevCallback | None = None,
) -> TrainResult:
    """Train ``values`` on the HJB loss; load the best development checkpoint at the end.

    Without a ``dev_callback`` (or without any finite development value) the last update is
    kept.

    Args:
        hjb: the HJB system.
        values: one value network per regime (indexed by regime).
        sampler: the collocation sampler.
        config: the optimisation settings.
        dev_callback: deploys the current greedy policy; returns ``{start: value}``.

    Returns:
        The :class:`TrainResult`.
    """
    generator = torch.Generator().manual_seed(int(config.seed))
    optimiser = torch.optim.Adam(values.parameters(), lr=config.learning_rate)
    schedule = torch.optim.lr_scheduler.LambdaLR(
        optimiser, lambda n: cosine_factor(n, 0, config.updates, config.lr_floor)
    )
    result = TrainResult()
    best_state = None
    dev_label = ""
    bar = tqdm(range(1, config.updates + 1), desc=f"solve {type(hjb).__name__}", unit="update",
               disable=not config.progress, dynamic_ncols=True)
    for n in bar:
        start = time.perf_counter()
        horizon = sampler.horizon(n - 1, config.updates)
        points = sampler.sample(config.batch_size, horizon, generator)
        loss = hjb.loss(list(values), points, config.residual_scale)
        optimiser.zero_grad(set_to_none=True)
        loss.backward()
        grad_norm = torch.nn.utils.clip_grad_norm_(values.parameters(), config.grad_clip)
        lr = optimiser.param_groups[0]["lr"]
        optimiser.step()
        schedule.step()
        result.train_seconds += time.perf_counter() - start
        if not torch.isfinite(loss):
            raise FloatingPointError(f"the HJB loss became {loss.item()} at update {n}")
        result.curve.append({"update": n, "loss": loss.item(), "lr": lr, "horizon": horizon,
                             "grad_norm": float(grad_norm)})
        if dev_callback is not None and (n % config.dev_interval == 0 or n == config.updates):
            start = time.perf_counter()
            dev = dev_callback()
            result.dev_seconds += time.perf_counter() - start
            score = sum(dev.values()) / len(dev)  # nan if every dev path of a start is invalid
            result.dev.append({"update": n, "score": score, **dev})
            if math.isfinite(score) and score > result.best_score:
                result.best_update, result.best_score = n, score
                best_state = copy.deepcopy(values.state_dict())
            dev_label = f"{score:.3f}"
        bar.set_postfix(loss=f"{loss.item():.3e}", dev=dev_label or "-", refresh=False)
    bar.close()
    if best_state is None:  # no development callback, or no finite development value
        if dev_callback is not None:
            warnings.warn("no development evaluation gave a finite value; keeping the last "
                          "update", RuntimeWarning, stacklevel=2)
        result.best_update = config.updates
    else:
        values.load_state_dict(best_state)
    return result


def residual_audit(
    hjb: BenchmarkHJB,
    values: Sequence[torch.nn.Module],
    points: StatePoints,
    quadrature: int = 5,
    chunk: int = 1024,
) -> dict[str, dict[str, float]]:
    """Residual statistics per regime on held-out ``points`` with ``quadrature`` nodes.

    Returns:
        ``{regime: {"rmse", "mean_abs", "max_abs", "points", "quadrature"}}`` with regime names
        ``"human"`` and ``"ai"``.
    """
    totals: dict[int, list[torch.Tensor]] = {r: [] for r in hjb.regimes}
    for lo in range(0, len(points), chunk):
        part = points.chunk(lo, lo + chunk)
        for r, res in hjb.residual(values, part, quadrature, create_graph=False).items():
            totals[r].append(res.total.detach().double())
    out = {}
    for r, parts in totals.items():
        res = torch.cat(parts)
        out[REGIME_NAMES[r]] = {
            "rmse": res.square().mean().sqrt().item(),
            "mean_abs": res.abs().mean().item(),
            "max_abs": res.abs().max().item(),
            "points": res.numel(),
            "quadrature": int(quadrature),
        }
    return out
