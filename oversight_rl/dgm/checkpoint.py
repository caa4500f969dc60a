"""Saving and loading solved benchmark networks (``network.pt`` in a solve run folder)."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import torch

from oversight_rl.common.sealed import load_sealed, save_sealed
from oversight_rl.dgm.greedy import GreedyHJBPolicy
from oversight_rl.dgm.hjb import BenchmarkHJB, OracleHJB, PureHumanHJB, StatePoints
from oversight_rl.dgm.network import DGMValue
from oversight_rl.physics.params import ModelParams
from oversight_rl.physics.recommender import NominalRecommender
from oversight_rl.physics.regimes import STARTS

CHECKPOINT_NAME = "network.pt"
CHECKPOINT_VERSION = 2  # 2: sealed with a digest (oversight_rl.common.sealed)
KIND = "solved DGM network"


@dataclass
class NetworkSpec:
    """What rebuilds a benchmark's networks: the benchmark, the architecture and the ansatz."""

    benchmark: str
    width: int
    depth: int
    offset: float


def build_hjb(
    benchmark: str,
    params: ModelParams,
    recommender: NominalRecommender | None = None,
    quadrature: int = 3,
) -> BenchmarkHJB:
    """The HJB system of ``benchmark`` (``"pure_human"`` or ``"oracle"``)."""
    if benchmark == "pure_human":
        return PureHumanHJB(params, quadrature)
    if benchmark == "oracle":
        return OracleHJB(params, recommender, quadrature)
    raise ValueError(f"benchmark={benchmark!r} is unknown; allowed: 'pure_human', 'oracle'")


def build_values(hjb: BenchmarkHJB, spec: NetworkSpec, dtype=torch.float32) -> torch.nn.ModuleList:
    """One :class:`DGMValue` per regime of ``hjb``, indexed by regime."""
    return torch.nn.ModuleList(
        DGMValue(hjb.params, hjb.in_features, spec.width, spec.depth, spec.offset)
        for _ in hjb.regimes
    ).to(dtype)


def save_networks(path: Path, values: torch.nn.ModuleList, spec: NetworkSpec,
                  params: ModelParams, **extra) -> None:
    save_sealed(path, KIND, {"version": CHECKPOINT_VERSION, "spec": asdict(spec),
                             "params": params.to_dict(), "state_dict": dict(values.state_dict()),
                             **extra})


def start_values(hjb: BenchmarkHJB, values, starts) -> dict[str, float]:
    """The networks' ``V_i(0, x0, z = 0, zeta = r0)`` for each start ``i``."""
    p = hjb.params
    dtype = next(values[0].parameters()).dtype
    one = torch.ones(1, dtype=dtype)
    points = StatePoints(0.0 * one, p.x0 * one, torch.zeros(1, 2, hjb.n_filters, dtype=dtype),
                         p.r0 * one if hjb.with_error else None)
    with torch.no_grad():
        row = hjb.inputs(points)
        return {s: float(values[STARTS[s]](row)[0]) for s in starts}


def load_solved(path: str | Path) -> tuple[BenchmarkHJB, torch.nn.ModuleList, NetworkSpec, dict]:
    """The HJB system, the networks (selected checkpoint), their spec and the whole stored
    dict of a ``network.pt`` (or of the run folder holding it)."""
    path = Path(path)
    if path.is_dir():
        path = path / CHECKPOINT_NAME
    if not path.is_file():
        raise FileNotFoundError(f"no solved network at {path}")
    data = load_sealed(path, KIND)
    if data.get("version") != CHECKPOINT_VERSION:
        raise ValueError(f"{path} has checkpoint version {data.get('version')}, "
                         f"expected {CHECKPOINT_VERSION}")
    spec, params = NetworkSpec(**data["spec"]), ModelParams(**data["params"])
    recommender = NominalRecommender(params) if spec.benchmark == "oracle" else None
    hjb = build_hjb(spec.benchmark, params, recommender)
    values = build_values(hjb, spec, next(iter(data["state_dict"].values())).dtype)
    values.load_state_dict(data["state_dict"])
    return hjb, values, spec, data


def load_policy(run_dir: str | Path, quadrature: int = 3) -> GreedyHJBPolicy:
    """The deployed greedy policy of a solve run folder (for ``evaluate policy=dgm``).

    The policy is only meaningful for the model parameters it was solved for; evaluate it with
    the same ``env.params``.
    """
    hjb, values, _, _ = load_solved(run_dir)
    return GreedyHJBPolicy(hjb, values, quadrature)


def load_oracle(run_dir: str, params: ModelParams):
    """The oracle's greedy policy from a solve folder, refused unless it was solved for
    ``params`` (a map beside it would compare two models)."""
    hjb, values, spec, _ = load_solved(run_dir)
    if spec.benchmark != "oracle":
        raise ValueError(f"oracle={run_dir} holds the {spec.benchmark} benchmark; allowed: a "
                         "solve folder of benchmark=oracle")
    if hjb.params != params:
        mine, theirs = params.to_dict(), hjb.params.to_dict()
        differ = [f"{k}={mine[k]} (oracle: {theirs[k]})" for k in mine if mine[k] != theirs[k]]
        raise ValueError(f"oracle={run_dir} was solved for other parameters: env.params."
                         f"{', '.join(differ)}; allowed: the oracle of the same env.params")
    return GreedyHJBPolicy(hjb, values)
